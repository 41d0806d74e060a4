"""The kernel cache folder follows every kernel source: an edit anywhere in core gives a new one."""

import os
import shutil
from pathlib import Path

import numba
import pytest

from uavpath_mission.core import _jit

CORE = Path(_jit.__file__).resolve().parent


def test_cache_folder_changes_with_any_core_source_and_the_numba_version(tmp_path):
    copy = tmp_path / "core"
    copy.mkdir()
    for f in CORE.glob("*.py"):
        shutil.copy(f, copy / f.name)
    base = _jit.cache_dir_for(copy, numba.__version__)
    assert base == _jit.cache_dir_for(copy, numba.__version__)
    assert base.parent == copy / "__pycache__"
    # A change in a file that other kernels inline (Numba alone would not notice it).
    geometry = copy / "geometry.py"
    geometry.write_bytes(geometry.read_bytes() + b"\n# edited\n")
    assert _jit.cache_dir_for(copy, numba.__version__) != base
    geometry.write_bytes((CORE / "geometry.py").read_bytes())
    assert _jit.cache_dir_for(copy, numba.__version__) == base
    assert _jit.cache_dir_for(copy, "0.0.0") != base


def test_the_running_kernels_use_that_folder():
    if "NUMBA_CACHE_DIR" in os.environ:
        pytest.skip("NUMBA_CACHE_DIR is set: the user's folder wins, by design")
    assert numba.config.CACHE_DIR == str(_jit.cache_dir_for(CORE, numba.__version__))
