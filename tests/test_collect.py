"""Trajectory collection: reproducible across executors, resumable, faithful, safe."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zarr

import rodocp
from rodocp.collect import CollectionSettings, collect
from rodocp.dataset import DatasetError, TrajectoryDataset
from rodocp.sim import SimulationError, Simulator

SETTINGS = CollectionSettings(trajectories=3, steps=15, seed=5, points_per_segment=4)


@pytest.fixture(scope="module")
def robot():
    return rodocp.load_robot("tendon_1seg")


@pytest.fixture(scope="module")
def reference(robot, tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.zarr"
    # fresh worker processes: bit-for-bit comparisons must not depend on what this test
    # process ran before (its in-process simulator and compiled functions are shared)
    collect(robot, path, SETTINGS, workers=2, progress=False)
    return TrajectoryDataset(path, robot)


def _assert_same(a: TrajectoryDataset, b: TrajectoryDataset):
    assert list(a.complete) == list(b.complete)
    for name in ("points", "base_positions", "base_rotations", "tip_position", "tensions",
                 "time", "iterations", "targets"):
        np.testing.assert_array_equal(a.array(name), b.array(name), err_msg=name)


def test_process_pool_and_dask_reproduce_exactly(robot, reference, tmp_path):
    collect(robot, tmp_path / "pool.zarr", SETTINGS, workers=2, progress=False)
    _assert_same(reference, TrajectoryDataset(tmp_path / "pool.zarr"))
    pytest.importorskip("dask.distributed")
    collect(robot, tmp_path / "dask.zarr", SETTINGS, workers=2, scheduler="local",
            progress=False)
    _assert_same(reference, TrajectoryDataset(tmp_path / "dask.zarr"))


def test_recorded_data_equal_the_simulator_and_schedule(robot, reference):
    k = 1
    traj = reference.trajectory(k)
    schedule = SETTINGS.schedule(robot.num_tendons, k)
    np.testing.assert_array_equal(traj["targets"], schedule.targets)
    sim = Simulator(robot, dt=SETTINGS.dt)
    shape = sim.reset()
    np.testing.assert_allclose(traj["points"][0], shape.subsample(4), atol=1e-12)
    for step in range(SETTINGS.steps):
        shape = sim.step(schedule.tension(step))
    np.testing.assert_allclose(traj["points"][-1], shape.subsample(4), atol=1e-12)
    np.testing.assert_allclose(traj["tip_position"][-1], shape.tip_position, atol=1e-12)
    np.testing.assert_allclose(traj["tensions"][1:], schedule.tensions(SETTINGS.steps))
    assert reference.attrs["robot_hash"] == robot.spec_hash()
    assert reference.attrs["settings"]["seed"] == 5 and "rodocp_version" in reference.attrs


def test_killed_collection_resumes_to_the_same_store(robot, reference, tmp_path):
    out = tmp_path / "killed.zarr"
    cmd = [sys.executable, "-m", "rodocp.cli", "collect", "tendon_1seg", "--trajectories", "3",
           "--steps", "15", "--seed", "5", "--points-per-segment", "4", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + 120
    try:
        while time.time() < deadline:
            try:
                if (np.asarray(zarr.open_group(str(out), mode="r")["status"][:]) == 1).any():
                    break
            except Exception:  # store not created yet
                pass
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    partial = TrajectoryDataset(out)
    assert 1 <= len(partial) <= 3
    subprocess.run(cmd + ["--resume"], check=True, capture_output=True)
    _assert_same(reference, TrajectoryDataset(out))


def test_failed_trajectory_is_recorded_then_retried(robot, tmp_path, monkeypatch):
    original = Simulator.step
    calls = {"n": 0}

    def flaky(self, tensions):
        calls["n"] += 1
        if calls["n"] == 20:  # during trajectory 1
            raise SimulationError("injected failure")
        return original(self, tensions)

    monkeypatch.setattr(Simulator, "step", flaky)
    out = tmp_path / "flaky.zarr"
    summary = collect(robot, out, SETTINGS, progress=False)
    assert (summary.completed, summary.failed) == (2, 1)
    data = TrajectoryDataset(out)
    assert data.failures == {1: "injected failure"} and list(data.complete) == [0, 2]
    again = collect(robot, out, SETTINGS, resume=True, progress=False)
    assert again.completed == 0 and again.skipped == 3  # policy "skip"
    again = collect(robot, out, SETTINGS, resume=True, on_failure="retry", progress=False)
    assert again.completed == 1 and again.total_complete == 3


def test_dataset_refuses_other_robot_and_bad_stores(reference, tmp_path):
    other = rodocp.load_robot("tendon_2seg")
    with pytest.raises(DatasetError, match="refusing to mix data of different robots"):
        TrajectoryDataset(reference.path, other)
    with pytest.raises(DatasetError, match="cannot resume .* collected for robot"):
        collect(other, reference.path, SETTINGS, resume=True, progress=False)
    with pytest.raises(DatasetError, match="cannot resume .* different settings"):
        collect(rodocp.load_robot("tendon_1seg"), reference.path,
                CollectionSettings(trajectories=3, steps=16, seed=5, points_per_segment=4),
                resume=True, progress=False)
    with pytest.raises(DatasetError, match="already exists; pass --resume"):
        collect(rodocp.load_robot("tendon_1seg"), reference.path, SETTINGS, progress=False)
    with pytest.raises(DatasetError, match="dataset not found"):
        TrajectoryDataset(tmp_path / "missing.zarr")
    bad = tmp_path / "bad.zarr"
    bad.mkdir()
    (bad / "zarr.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not a readable rodocp dataset"):
        TrajectoryDataset(bad)
