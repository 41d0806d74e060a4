"""``uavpath-mission`` entry point: parse arguments, run one command, map errors to exit codes."""

from __future__ import annotations

import argparse
import gc
import importlib
import sys
from collections.abc import Sequence
from typing import TextIO

from ..errors import InputError, UavpathError
from .exit_codes import ExitCode

# Every command: its module in this package and the line ``--help`` shows for it (the same as the
# module's own; tests/cli/test_startup.py checks). Only the module of the command being run is
# imported, so ``--help`` loads no NumPy or Numba, ``show`` no planner, ``plan`` no Dask.
COMMANDS = {
    "plan": ("plan_cmd", "plan a path for a scenario file and validate it"),
    "compare": ("compare_cmd", "run several planners over several seeds and compare them"),
    "tune": ("tune_cmd", "choose population, iterations and waypoints greedily (paper)"),
    "show": ("show_cmd", "print a .plan or .waypoints file as a table of items, and check it"),
    "upload": ("link_cmd", "upload a .plan or .waypoints file and verify it by downloading it back"),
    "download": ("link_cmd", "download the vehicle's mission into a .plan or .waypoints file"),
    "clear": ("link_cmd", "clear the vehicle's mission, fence and rally points, and check"),
    "sim": ("sim_cmd", "run a mock vehicle (mission protocol, optional faults) until interrupted"),
    "fly": ("fly_cmd", "arm, start the vehicle's mission, follow it, and check the flown track"),
    "sweep": ("sweep_cmd", "run scenarios x planners x seeds x parameter grids on Dask, to a table"),
}
_ADDS_SEVERAL = {"link_cmd": "add_parsers"}  # upload, download and clear; the others have add_parser


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad option in one line and exits 2, without the usage dump."""

    def error(self, message: str):  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser with the full options of ``commands`` (default: all of them).

    The other commands are listed with their help line only (enough for ``--help`` and for an
    unknown command's error), so their modules are not imported.
    """
    wanted = {COMMANDS[c][0] for c in (COMMANDS if commands is None else commands) if c in COMMANDS}
    parser = _Parser(prog="uavpath-mission", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    added = set()
    for name, (module, help_line) in COMMANDS.items():
        if module not in wanted:
            sub.add_parser(name, help=help_line)
        elif module not in added:  # a module's commands are listed together, in this order
            added.add(module)
            mod = importlib.import_module(f".{module}", __package__)
            getattr(mod, _ADDS_SEVERAL.get(module, "add_parser"))(sub)
    return parser


def command_of(argv: Sequence[str]) -> str | None:
    """The command word of ``argv``: its first argument that is not an option (the top level has
    only ``-h``)."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: list[str] | None = None, stdout: TextIO | None = None, stderr: TextIO | None = None) -> int:
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        command = command_of(argv)
        args = build_parser([command] if command in COMMANDS else []).parse_args(argv)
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
    code = main()
    # The interpreter's collections at exit would walk again every object that NumPy, Numba and
    # pyproj made (about 0.1 s of a 1 s warm ``plan``): collect once (finalizers run as usual),
    # then freeze the survivors so that those last collections skip them.
    gc.collect()
    gc.freeze()
    sys.exit(code)
