"""Typed errors. Library code raises these; only the CLI turns them into messages and exit codes."""

import json


class UavpathError(Exception):
    """Base of every error this package raises on purpose."""


class InputError(UavpathError):
    """Bad input from the user: a file, a key or a value. The CLI exits with code 2."""


class ScenarioError(InputError):
    """A scenario file that cannot be read or does not describe a possible world.

    ``source`` names the file, ``key`` the dotted key path (``obstacles[2].radius_m``) and
    ``value`` the offending value, so the message can name all three on one line.
    """

    def __init__(self, source: str, key: str, problem: str, value: object = None, *, has_value: bool = True):
        self.source = source
        self.key = key
        self.problem = problem
        self.value = value
        self.has_value = has_value
        super().__init__(self.one_line())

    def one_line(self) -> str:
        source = self.source if self.source.isprintable() else json.dumps(self.source)
        where = f"{source}: {self.key}" if self.key else source
        if self.has_value:
            return f"{where}: {self.problem} (got {self.value!r})"
        return f"{where}: {self.problem}"


class PlanningError(UavpathError):
    """A planner could not run (not: could not find a path, which is a status)."""


class ValidationError(UavpathError):
    """The independent validator rejected a path; raised where a caller must not go on."""


class LinkError(UavpathError):
    """The link or the vehicle failed: no heartbeat, a refused or unverified transfer. Exit 1."""
