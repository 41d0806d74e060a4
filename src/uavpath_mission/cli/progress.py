"""A one-line progress bar on a terminal; silent when the stream is not a terminal."""

from __future__ import annotations

import math
from typing import TextIO

WIDTH = 30


class ProgressBar:
    def __init__(self, stream: TextIO, label: str):
        self.stream = stream
        self.label = label
        self.enabled = hasattr(stream, "isatty") and stream.isatty()
        self.shown = False

    def __call__(self, done: int, total: int, best: float) -> None:
        if not self.enabled:
            return
        filled = int(WIDTH * done / max(total, 1))
        bar = "#" * filled + "." * (WIDTH - filled)
        shown = f"{best:.3f}" if math.isfinite(best) else "-"  # APF has no path until it stops
        self.stream.write(f"\r{self.label} [{bar}] {done}/{total}  best cost {shown}")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
