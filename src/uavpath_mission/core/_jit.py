"""The one Numba entry point. Every kernel in ``core`` is decorated with :func:`kernel`.

Disk caching is always on so a second process starts without compiling. ``fastmath`` stays off:
the kernels are checked against NumPy twins to ~1e-12 and must stay deterministic.

Numba decides whether a cached kernel is stale from the time stamp of the kernel's *own* file,
so a kernel that inlines one from another file (``cost`` calls ``geometry`` and ``broadphase``,
``boa`` calls ``cost``) would keep running the old code after that other file changed: a
``git pull`` in a working tree, or an edit, could silently run yesterday's collision test. So
the cache goes to a folder named after a hash of every source file in ``core`` and the Numba
version: any change to any kernel gives a fresh cache. ``NUMBA_CACHE_DIR``, if set, wins.
"""

import contextlib
import hashlib
import os
from pathlib import Path

import numba
from numba import njit

_FLAGS = {"cache": True, "fastmath": False, "error_model": "numpy", "nogil": True}


def cache_dir_for(core: Path, numba_version: str) -> Path:
    """``core/__pycache__/numba-<hash of the sources and the Numba version>``."""
    digest = hashlib.sha256(numba_version.encode())
    for source in sorted(core.glob("*.py")):
        digest.update(source.name.encode() + b"\0" + source.read_bytes())
    return core / "__pycache__" / f"numba-{digest.hexdigest()[:16]}"


# The threads of a ``parallel=True`` kernel sleep while they wait for work instead of spinning
# (GNU OpenMP spins for a while by default). A spinning thread keeps its core busy, so on a machine
# whose other cores are taken each parallel region waits for the descheduled thread: measured on a
# 2-core machine with one core busy elsewhere, the BOA run of fig11 took 2.7 s instead of 0.46 s
# (benchmarks/results/startup.md). Read by OpenMP when the first parallel kernel starts its threads,
# i.e. after this line; a value set by the user wins. A short spin does not pay either: with
# GOMP_SPINCOUNT=10000 a 50-path batch at 1000 spheres ran 1.86x faster on 2 threads than on 1
# on an idle machine (0.60x passive), but 0.22x with one core busy elsewhere (0.95x passive),
# and default BOA plans of fig11 and fig12 gained nothing (2026-12-13).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

if not os.environ.get("NUMBA_CACHE_DIR"):
    # Read by Numba when each kernel is decorated, i.e. after this line. A folder that cannot be
    # written (a read-only install) makes Numba fall back to its own user-wide cache.
    numba.config.CACHE_DIR = str(cache_dir_for(Path(__file__).resolve().parent, numba.__version__))


def kernel(fn=None, *, parallel: bool = False):
    """Compile ``fn`` with the project's Numba flags (``parallel=True`` for ``prange`` loops)."""

    def wrap(f):
        return njit(parallel=parallel, **_FLAGS)(f)

    return wrap(fn) if fn is not None else wrap


def thread_count() -> int:
    """Threads a parallel kernel called from this Python thread would use now."""
    return numba.get_num_threads()


@contextlib.contextmanager
def threads(n: int):
    """Run parallel kernels on ``n`` threads inside the block (Numba's setting is per Python
    thread), and restore the previous count after it."""
    before = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(before)
