"""Argument types shared by the commands."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import InputError
from ..link.connections import Connection, parse_connection
from ..link.signing import signing_key


def positive_int(minimum: int, maximum: int | None = None):
    """An integer option in [minimum, maximum]; the limits match the scenario file's."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}, got {value}")
        return value

    return parse


def rtl_altitude(text: str) -> float:
    """``--rtl-alt M``: the vehicle's RTL return altitude, metres above where it armed (0 allowed:
    both firmwares then return at the current altitude); the scenario key's limits."""
    from ..scenario.load import MAX_RTL_ALT_M

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres, got {text!r}") from None
    if not (math.isfinite(v) and 0.0 <= v <= MAX_RTL_ALT_M):
        raise argparse.ArgumentTypeError(f"must be in [0, {MAX_RTL_ALT_M:g}] m above home, got {text}")
    return v


def check_plot_target(path: Path | None) -> None:
    """A plot file must be of a kind matplotlib writes without extra software."""
    if path is not None and path.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise InputError(f"--plot {path}: the file must end in .png, .svg or .pdf")
    if path is not None and path.is_dir():
        raise InputError(f"--plot {path}: is a folder")


def check_out_dir(path: Path | None) -> None:
    """Fail before planning, not after, when --out cannot be a folder."""
    if path is not None and path.exists() and not path.is_dir():
        raise InputError(f"--out {path}: exists and is not a folder")
    if path is not None and path.parent != path and path.parent.exists() and not path.parent.is_dir():
        raise InputError(f"--out {path}: {path.parent} is not a folder")


def connection_arg(text: str) -> Connection:
    """A connection string (pymavlink or MAVSDK spelling), checked while the options are parsed."""
    try:
        return parse_connection(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def signing_key_arg(text: str) -> bytes:
    """64 hex digits, or a passphrase hashed with SHA-256."""
    try:
        return signing_key(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
