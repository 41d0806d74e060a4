"""Seeded link and vehicle faults for the mock vehicle: what a bad radio and a bad day do.

A ``FaultProfile`` says, for each direction, how often a message is lost or duplicated and how
long it may be held back (every copy waits its own uniform 0..``delay_ms``, so messages overtake
each other), and which vehicle faults to play: a NACK of item N, a reboot in the middle of an
upload, or a vehicle that hears but never answers. Profiles are TOML files in ``sitl_fixtures/``
(see its README); ``load_profile("lossy-radio-20")`` reads the first ``lossy-radio-20.toml`` of
``fixtures_dirs()``: ``$UAVPATH_SITL_FIXTURES``, the source tree's ``sitl_fixtures/`` (a checkout or
an editable install), then the copy a wheel installs in ``<sys.prefix>/share/uavpath-mission/``.

``FaultyLink`` applies the link part, sans-IO like the protocol machines: hand it what crosses
the link with the time, deliver what it returns, and ask ``due(now)`` for what it held back. Each
direction draws from its own ``random.Random`` seeded from the profile's ``seed``, so a run is
repeatable message for message (given the same traffic).

Directions are named from the vehicle: ``uplink`` is ground station -> vehicle (``incoming``),
``downlink`` is vehicle -> ground station (``outgoing``).
"""

from __future__ import annotations

import heapq
import itertools
import math
import os
import random
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from ..errors import InputError
from ..link.messages import Heartbeat, Message, MissionResult

UPLINK = "uplink"  # ground station -> vehicle
DOWNLINK = "downlink"  # vehicle -> ground station
MAX_DELAY_MS = 10_000.0
MAX_SILENCE_S = 600.0
FIXTURES_ENV = "UAVPATH_SITL_FIXTURES"
SOURCE_FIXTURES = Path(__file__).resolve().parents[3] / "sitl_fixtures"  # src/uavpath_mission/sim/ -> repo
INSTALLED_FIXTURES = ("share", "uavpath-mission", "sitl_fixtures")  # under sys.prefix: pyproject's data-files


def fixtures_dirs() -> list[Path]:
    """Where profiles are looked for, first match wins: ``$UAVPATH_SITL_FIXTURES`` (when set), the
    source tree's ``sitl_fixtures/`` (when it exists: an installed copy's parents are no repository),
    ``<sys.prefix>/share/uavpath-mission/sitl_fixtures`` (what ``pip install .`` puts there)."""
    dirs = [Path(env)] if (env := os.environ.get(FIXTURES_ENV)) else []
    if SOURCE_FIXTURES.is_dir():
        dirs.append(SOURCE_FIXTURES)
    dirs.append(Path(sys.prefix).joinpath(*INSTALLED_FIXTURES))
    return dirs


def fixtures_dir() -> Path:
    """The first folder of ``fixtures_dirs()`` that exists (the installed one when none does)."""
    dirs = fixtures_dirs()
    return next((d for d in dirs if d.is_dir()), dirs[-1])


def available_profiles() -> list[str]:
    """The profile names ``load_profile`` finds, sorted (``clean`` always: it is built in)."""
    names = {"clean"}
    for d in fixtures_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.toml"))
    return sorted(names)


@dataclass(frozen=True)
class Direction:
    """One direction of the link: loss and duplication probabilities, and the longest delay."""

    loss: float = 0.0
    duplicate: float = 0.0  # a delivered message is delivered a second time
    delay_ms: float = 0.0  # each copy waits uniform(0, delay_ms): delays reorder

    def __post_init__(self):
        for name in ("loss", "duplicate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1], not {v!r}")
        if not (isinstance(self.delay_ms, (int, float)) and 0.0 <= self.delay_ms <= MAX_DELAY_MS):
            raise ValueError(f"delay_ms must be in [0, {MAX_DELAY_MS:g}], not {self.delay_ms!r}")

    @property
    def clean(self) -> bool:
        return self.loss == 0.0 and self.duplicate == 0.0 and self.delay_ms == 0.0


@dataclass(frozen=True)
class FaultProfile:
    """Everything that goes wrong, seeded. The default is a clean link and a well-behaved vehicle."""

    name: str = "clean"
    description: str = ""
    uplink: Direction = field(default_factory=Direction)  # ground station -> vehicle
    downlink: Direction = field(default_factory=Direction)  # vehicle -> ground station
    nack_item: int | None = None  # every upload's item N is refused with ``nack_result``
    nack_result: MissionResult = MissionResult.INVALID_PARAM7
    reboot_after_items: int | None = None  # once, after the vehicle has taken N upload items
    reboot_silence_s: float = 3.0  # how long the reboot keeps it silent
    silent: bool = False  # the vehicle hears but answers nothing: only its heartbeat goes out
    seed: int = 0

    def __post_init__(self):
        if self.nack_item is not None and (type(self.nack_item) is not int or self.nack_item < 0):
            raise ValueError(f"nack_item must be an item number >= 0, not {self.nack_item!r}")
        object.__setattr__(self, "nack_result", MissionResult(self.nack_result))
        if self.nack_result == MissionResult.ACCEPTED:
            raise ValueError("nack_result must be a refusal, not ACCEPTED")
        if self.reboot_after_items is not None and (type(self.reboot_after_items) is not int
                                                    or self.reboot_after_items < 1):
            raise ValueError(f"reboot_after_items must be >= 1, not {self.reboot_after_items!r}")
        if not (isinstance(self.reboot_silence_s, (int, float)) and 0.0 <= self.reboot_silence_s <= MAX_SILENCE_S):
            raise ValueError(f"reboot_silence_s must be in [0, {MAX_SILENCE_S:g}] s, not {self.reboot_silence_s!r}")

    def summary(self) -> str:
        """One line: what this profile does ('clean link' when nothing)."""
        parts = []
        for label, d in ((UPLINK, self.uplink), (DOWNLINK, self.downlink)):
            if not d.clean:
                parts.append(f"{label} {d.loss:.0%} loss, {d.duplicate:.0%} duplicates, {d.delay_ms:g} ms jitter")
        if self.nack_item is not None:
            parts.append(f"NACK of item {self.nack_item} with {self.nack_result.name}")
        if self.reboot_after_items is not None:
            parts.append(f"reboot after {self.reboot_after_items} items ({self.reboot_silence_s:g} s silent)")
        if self.silent:
            parts.append("silent vehicle")
        return "; ".join(parts) or "clean link"


CLEAN = FaultProfile()

_TOP_KEYS = {"name", "description", "seed", "loss", "duplicate", "delay_ms", UPLINK, DOWNLINK, "nack_item",
             "nack_result", "reboot_after_items", "reboot_silence_s", "silent"}
_DIRECTION_KEYS = {"loss", "duplicate", "delay_ms"}


def load_profile(name_or_path: str | os.PathLike) -> FaultProfile:
    """A profile by name (``NAME.toml`` in the first of ``fixtures_dirs()`` that has it) or from a
    TOML file; InputError naming the file and the key for anything wrong, or for an unknown name the
    names available and the folders searched. ``clean`` exists even without any folder."""
    text = os.fspath(name_or_path)
    path = Path(text)
    looks_like_file = path.suffix == ".toml" or os.sep in text or "/" in text
    if not looks_like_file:
        dirs = fixtures_dirs()
        found = next((d / f"{text}.toml" for d in dirs if (d / f"{text}.toml").is_file()), None)
        if found is None:
            if text == "clean":
                return CLEAN
            looked = ", ".join(f"{d}" + ("" if d.is_dir() else " (missing)") for d in dirs)
            raise InputError(f"fault profile {text!r} not found (available: {', '.join(available_profiles())}; "
                             f"looked in {looked})")
        path = found
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"fault profile {path}: cannot read it: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"fault profile {path}: not valid TOML: {exc}") from None
    return profile_from_dict(data, source=str(path), default_name=path.stem)


def profile_from_dict(data: dict[str, Any], *, source: str = "<profile>", default_name: str = "custom") -> FaultProfile:
    """A profile from the keys of a profile file (see ``sitl_fixtures/README.md``)."""

    def bad(key: str, problem: str, value: Any = None, has_value: bool = True) -> InputError:
        got = f" (got {value!r})" if has_value else ""
        return InputError(f"fault profile {source}: {key}: {problem}{got}")

    for key in data:
        if key not in _TOP_KEYS:
            raise bad(key, f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})", has_value=False)

    def number(key: str, value: Any, low: float, high: float) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise bad(key, "must be a number", value)
        if not low <= value <= high:
            raise bad(key, f"must be in [{low:g}, {high:g}]", value)
        return float(value)

    def integer(key: str, value: Any, low: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(key, "must be an integer", value)
        if value < low:
            raise bad(key, f"must be >= {low}", value)
        return value

    limits = {"loss": (0.0, 1.0), "duplicate": (0.0, 1.0), "delay_ms": (0.0, MAX_DELAY_MS)}
    both = {k: number(k, data[k], *limits[k]) for k in _DIRECTION_KEYS if k in data}
    directions = {}
    for d in (UPLINK, DOWNLINK):
        own = data.get(d, {})
        if not isinstance(own, dict):
            raise bad(d, "must be a table of loss, duplicate, delay_ms", own)
        for key in own:
            if key not in _DIRECTION_KEYS:
                raise bad(f"{d}.{key}", f"unknown key (known: {', '.join(sorted(_DIRECTION_KEYS))})", has_value=False)
        values = dict(both)
        values.update({k: number(f"{d}.{k}", v, *limits[k]) for k, v in own.items()})
        directions[d] = Direction(**values)

    kw: dict[str, Any] = {"name": data.get("name", default_name), "description": data.get("description", "")}
    for key in ("name", "description"):
        if not isinstance(kw[key], str):
            raise bad(key, "must be a string", kw[key])
    if "seed" in data:
        kw["seed"] = integer("seed", data["seed"], 0)
    if "nack_item" in data:
        kw["nack_item"] = integer("nack_item", data["nack_item"], 0)
    if "nack_result" in data:
        kw["nack_result"] = _result(data["nack_result"], lambda p, v: bad("nack_result", p, v))
    if "reboot_after_items" in data:
        kw["reboot_after_items"] = integer("reboot_after_items", data["reboot_after_items"], 1)
    if "reboot_silence_s" in data:
        kw["reboot_silence_s"] = number("reboot_silence_s", data["reboot_silence_s"], 0.0, MAX_SILENCE_S)
    if "silent" in data:
        if not isinstance(data["silent"], bool):
            raise bad("silent", "must be true or false", data["silent"])
        kw["silent"] = data["silent"]
    return FaultProfile(uplink=directions[UPLINK], downlink=directions[DOWNLINK], **kw)


def _result(value: Any, bad) -> MissionResult:
    names = ", ".join(r.name for r in MissionResult if r != MissionResult.ACCEPTED)
    if isinstance(value, str):
        key = value.strip().upper().removeprefix("MAV_MISSION_")
        if key in MissionResult.__members__ and key != "ACCEPTED":
            return MissionResult[key]
        raise bad(f"must be a MAV_MISSION_RESULT refusal ({names})", value)
    if isinstance(value, int) and not isinstance(value, bool) and value in {int(r) for r in MissionResult} and value:
        return MissionResult(value)
    raise bad(f"must be a MAV_MISSION_RESULT refusal ({names}) or its number 1..15", value)


@dataclass
class Counters:
    offered: int = 0  # messages handed to the link
    dropped: int = 0  # lost (or muted)
    duplicated: int = 0  # delivered twice
    delayed: int = 0  # copies held back


class Due(NamedTuple):
    incoming: list[Message]  # to the vehicle
    outgoing: list[Message]  # to the ground station


class FaultyLink:
    """The link part of a ``FaultProfile`` as a sans-IO filter, one seeded stream per direction.

    ``incoming(msgs, now)`` (ground station -> vehicle) and ``outgoing(msgs, now)`` (vehicle ->
    ground station) return the messages to deliver now; delayed copies come out of ``due(now)``
    once their time has come (``next_due_s`` says when). ``mute(until_s)`` drops everything in
    both directions, queued copies included, until then (a reboot). A ``silent`` profile lets
    only the vehicle's heartbeats out.
    """

    def __init__(self, profile: FaultProfile = CLEAN):
        self.profile = profile
        self._rng = {d: random.Random(f"{profile.seed}/{d}") for d in (UPLINK, DOWNLINK)}
        self._direction = {UPLINK: profile.uplink, DOWNLINK: profile.downlink}
        self.counters = {UPLINK: Counters(), DOWNLINK: Counters()}
        self._queue: list[tuple[float, int, str, Message]] = []
        self._n = itertools.count()
        self.muted_until_s: float | None = None

    def muted(self, now_s: float) -> bool:
        return self.muted_until_s is not None and now_s < self.muted_until_s

    def mute(self, until_s: float) -> None:
        self.muted_until_s = until_s
        for _, _, d, _ in self._queue:
            self.counters[d].dropped += 1
        self._queue.clear()

    def incoming(self, msgs: list[Message], now_s: float) -> list[Message]:
        return self._pass(UPLINK, msgs, now_s)

    def outgoing(self, msgs: list[Message], now_s: float) -> list[Message]:
        if self.profile.silent:
            msgs = [m for m in msgs if isinstance(m, Heartbeat)]
        return self._pass(DOWNLINK, msgs, now_s)

    @property
    def next_due_s(self) -> float | None:
        return self._queue[0][0] if self._queue else None

    def due(self, now_s: float) -> Due:
        out = Due([], [])
        while self._queue and self._queue[0][0] <= now_s:
            _, _, d, msg = heapq.heappop(self._queue)
            (out.incoming if d == UPLINK else out.outgoing).append(msg)
        return out

    def _pass(self, d: str, msgs: list[Message], now_s: float) -> list[Message]:
        rng, spec, c = self._rng[d], self._direction[d], self.counters[d]
        now_list: list[Message] = []
        for msg in msgs:
            c.offered += 1
            if self.muted(now_s):
                c.dropped += 1
                continue
            if spec.loss and rng.random() < spec.loss:
                c.dropped += 1
                continue
            copies = 1
            if spec.duplicate and rng.random() < spec.duplicate:
                c.duplicated += 1
                copies = 2
            for _ in range(copies):
                if spec.delay_ms:
                    c.delayed += 1
                    due = now_s + rng.uniform(0.0, spec.delay_ms) / 1000.0
                    heapq.heappush(self._queue, (due, next(self._n), d, msg))
                else:
                    now_list.append(msg)
        return now_list
