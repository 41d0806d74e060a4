"""The main job under every fault profile: plan, export, upload to the embedded mock, verify, fly.

Every shipped scenario is planned (30 iterations), uploaded with ``--upload sim:PROFILE --fly`` to a
mock whose clock runs 20x faster, and flown. The upload either verifies or the command fails cleanly
(exit 1, one line, nothing flown); a clean or 20 %-lossy link must verify. A verified mission is
flown to the landing over the same faulty link, and the validator accepts the flown track (its
telemetry gaps filled with the mission's route) against the scenario's world.
"""

import io
import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from uavpath_mission.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = sorted((ROOT / "missions").glob("*.toml"))
PROFILES = sorted(p.stem for p in (ROOT / "sitl_fixtures").glob("*.toml"))
MUST_VERIFY = {"clean", "lossy-radio-20"}
# Profiles meant to fail get short timeouts, so a dead link ends in seconds, not minutes.
FAST_FAIL = {"silent": ("--timeout", "0.3", "--retries", "2"), "lossy-radio-70": ("--timeout", "0.3", "--retries", "2")}


def job(scenario: Path, profile: str, firmware: str):
    out, err = io.StringIO(), io.StringIO()
    argv = ["plan", str(scenario), "--iterations", "30", "--seed", "1", "--json", "--firmware", firmware,
            "--upload", f"sim:{profile}", "--fly", "--sim-speed", "20", *FAST_FAIL.get(profile, ())]
    code = main(argv, stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def results():
    cases = [(s, p, "ardupilot" if i % 2 == 0 else "px4") for i, s in enumerate(MISSIONS) for p in PROFILES]
    with ThreadPoolExecutor(max_workers=6) as pool:
        futures = {(s.stem, p): pool.submit(job, s, p, fw) for s, p, fw in cases}
        yield {k: f.result() for k, f in futures.items()}


def test_the_profiles_are_all_there():
    assert {"clean", "lossy-radio-20", "lossy-radio-70", "flaky-nack", "reboot-mid-upload", "silent"} <= set(PROFILES)


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("scenario", [m.stem for m in MISSIONS])
def test_upload_verifies_or_fails_cleanly(results, scenario, profile):
    code, out, err = results[(scenario, profile)]
    assert code in (0, 1), err
    summary = json.loads(out)  # one JSON object either way
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    if code == 0:
        assert summary["upload"]["simulated"] and summary["upload"]["verified"]["mission"] == summary["mission"]["items"]
        assert "upload_error" not in summary
        fly = summary["fly"]
        assert fly["landed"] and fly["validation"] == {"ok": True, "violations": []}, fly
        assert fly["max_offset_m"] < 0.05 and fly["length_m"] >= summary["length_m"] - 0.05, fly
    else:
        assert len(lines) == 1, err
        assert profile not in MUST_VERIFY, lines[0]
        if profile == "flaky-nack":
            assert "mission item 3" in lines[0] and "INVALID_PARAM7" in lines[0], lines[0]
        assert summary.get("upload_error") and "upload" not in summary and "fly" not in summary
