"""The thread count a run uses: chosen from the work per call, never changing the path."""

import numba
import numpy as np
import pytest
from worlds import MISSIONS

from uavpath_mission.cli.study import problem_of
from uavpath_mission.planning.run import plan, threads_for
from uavpath_mission.scenario.load import load_scenario


def fig(name):
    sc = load_scenario(next(m for m in MISSIONS if m.name.startswith(name)))
    return sc, problem_of(sc, sc.planner)


def test_the_threshold_decides_and_the_current_count_is_restored():
    _, problem = fig("fig08")
    before = numba.get_num_threads()
    assert threads_for(problem, 50, 5, min_call_s=float("inf")) == 1
    assert threads_for(problem, 50, 5, min_call_s=0.0) == before
    assert threads_for(problem, 50, 5) in (1, before)
    assert numba.get_num_threads() == before


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two threads")
@pytest.mark.parametrize("name, algorithm", [("fig11", "boa"), ("fig12", "pso")])
def test_one_thread_or_two_give_the_same_path(name, algorithm):
    sc, problem = fig(name)
    runs = [plan(problem, algorithm, seed=3, iterations=20, population=sc.planner.population,
                 n_points=sc.planner.max_waypoints, threads=t) for t in (1, 2)]
    assert np.array_equal(runs[0].path, runs[1].path)
    assert runs[0].breakdown == runs[1].breakdown
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
