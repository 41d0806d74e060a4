"""Atomic output: a set of files is written whole or not at all, and a failure names its target."""

import os

import pytest

from uavpath_mission.files import write_atomic, write_atomic_all


def test_a_set_is_written_whole_and_readable_by_others(tmp_path):
    a, b = tmp_path / "m.plan", tmp_path / "sub" / "m.waypoints"
    write_atomic_all([(a, "plan\n"), (b, b"wpl\n")])
    assert a.read_text() == "plan\n" and b.read_bytes() == b"wpl\n"
    assert os.stat(a).st_mode & 0o777 == 0o644
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan", "sub"]  # no temporary left


def test_a_target_that_cannot_be_written_leaves_none_of_the_set(tmp_path):
    old = tmp_path / "m.plan"
    old.write_text("old\n")
    blocked = tmp_path / "m.waypoints"
    blocked.mkdir()  # a folder where the file should go
    with pytest.raises(OSError) as info:
        write_atomic_all([(old, "new\n"), (blocked, "wpl\n"), (tmp_path / "m.geojson", "{}")])
    assert info.value.filename == str(blocked) and "directory" in info.value.strerror.lower()
    assert old.read_text() == "old\n"  # not replaced: the set failed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan", "m.waypoints"]


def test_a_failure_names_the_target_not_the_temporary_file(tmp_path):
    a_file = tmp_path / "f"
    a_file.write_text("x")
    with pytest.raises(OSError) as info:
        write_atomic(a_file / "m.plan", "x")  # its folder would have to be a file
    assert info.value.filename == str(a_file / "m.plan")
    assert a_file.read_text() == "x"
