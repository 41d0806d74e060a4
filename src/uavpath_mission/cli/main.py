"""``uavpath-mission`` entry point: parse arguments, run one command, map errors to exit codes."""

from __future__ import annotations

import argparse
import sys
from typing import TextIO

from ..errors import InputError, UavpathError
from . import compare_cmd, fly_cmd, link_cmd, plan_cmd, show_cmd, sim_cmd, tune_cmd  # fly_cmd: the fly command
from .exit_codes import ExitCode
from .sweep_cmd import add_parser as add_sweep_parser  # sweep: grids of runs on Dask


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad option in one line and exits 2, without the usage dump."""

    def error(self, message: str):  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavpath-mission", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    plan_cmd.add_parser(sub)
    compare_cmd.add_parser(sub)
    tune_cmd.add_parser(sub)
    show_cmd.add_parser(sub)
    link_cmd.add_parsers(sub)
    sim_cmd.add_parser(sub)
    fly_cmd.add_parser(sub)  # fly: arm, start, follow, check the track
    add_sweep_parser(sub)  # sweep: scenario x algorithm x seed x parameter grid on Dask
    return parser


def main(argv: list[str] | None = None, stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    try:
        args = build_parser().parse_args(argv)
        return int(args.run(args, stdout, stderr))
    except InputError as exc:
        print(f"error: {exc}", file=stderr)
        return ExitCode.BAD_INPUT
    except UavpathError as exc:
        print(f"error: {exc}", file=stderr)
        return ExitCode.FAILED
    except OSError as exc:  # a file we were asked to write could not be written
        print(f"error: {exc.filename or ''}: {exc.strerror or exc}", file=stderr)
        return ExitCode.FAILED
    except KeyboardInterrupt:
        print("interrupted", file=stderr)
        return ExitCode.INTERRUPTED


def entry_point() -> None:
    sys.exit(main())
