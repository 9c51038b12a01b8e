"""Fixtures shared by the jobs tests: the deploy tests' program, perceptrons and arena, the slow
suite's 60-s deploys (``side_by_side``), and the calibration tests' ambient recordings (``rec``,
written once per session)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from deploy_helpers import WALL_FOLLOWER, paced_deploy, run_faulty_deploy
from khepera_s2r.control.perceptron import load_detectors
from khepera_s2r.sim.arena import load_arena
from simulated_recordings import BRIGHT_ROOMS, ambient_recording


@pytest.fixture(scope="module")
def wall_follower() -> Path:
    return WALL_FOLLOWER


@pytest.fixture(scope="module")
def detectors():
    return load_detectors()


@pytest.fixture(scope="module")
def arena():
    return load_arena("paper")


# the 60-s deploys in real time, by test: what each lives, from its parameters
SIXTY_S = {
    "test_a_60_s_deploy_with_line_faults_and_a_stall": lambda d, p: run_faulty_deploy(
        d, WALL_FOLLOWER, 60, 2, p["drop"], p["corrupt"], p["direction"], p["baud"]),
    "test_a_60_s_deploy_keeps_its_planned_period": lambda d, p: paced_deploy(
        d, WALL_FOLLOWER, 60, p["baud"]),
}


@pytest.fixture(scope="session")
def side_by_side(request, tmp_path_factory):
    """The selected tests' 60-s deploys, all started at the first one's need, by node id. Each
    waits on its fake robot's clock far more than on the CPU, so six side by side take the wall
    time of one (a busy host's overruns are what the tests count, not a failure)."""
    chosen = [i for i in request.session.items if getattr(i, "originalname", None) in SIXTY_S]
    with ThreadPoolExecutor(len(chosen)) as pool:
        yield {i.nodeid: pool.submit(SIXTY_S[i.originalname], tmp_path_factory.mktemp("deploy"),
                                     i.callspec.params) for i in chosen}


@pytest.fixture(scope="session")
def rec(tmp_path_factory):
    """Ambient recordings of 30 s per room, written once per test session (the refit tests and
    the hits tests read the same ones)."""
    d = tmp_path_factory.mktemp("recordings")
    return {name: ambient_recording(load_arena(name), d / f"{name}-ambient.mcap")
            for name in ("paper",) + BRIGHT_ROOMS}
