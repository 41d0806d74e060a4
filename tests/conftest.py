"""Make ``tests/reference.py`` (the NumPy twins of the kernels) importable as ``reference``.

pytest runs with ``--import-mode=importlib``, which does not put test folders on ``sys.path``.
"""

import os
import sys
from pathlib import Path

from hypothesis import settings

# `make test` (the README's command, and so CI) runs the property tests derandomized: the same
# examples on every run, so a red run can be reproduced and a green one stays green. Plain
# `pytest` keeps drawing new examples, which is how new counterexamples are found.
settings.register_profile("derandomized", derandomize=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

_TESTS = str(Path(__file__).resolve().parents[0])
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)


import pytest  # noqa: E402
from interop import mavsdk_mission_raw  # noqa: E402


@pytest.fixture(scope="session")
def mission_raw():
    """MAVSDK's MissionRaw plugin (its file importers) on a GENERIC autopilot over 127.0.0.1."""
    with mavsdk_mission_raw() as mr:
        yield mr
