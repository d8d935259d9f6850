"""The simulator's contract on hostile but admissible inputs: every step is taken, or a
SimulationError keeps the state; the step taken is the BDF-α step."""

import json
from pathlib import Path

import numpy as np
import pytest

import rodocp
from rodocp.collect import CollectionSettings
from rodocp.data import HOSTILE_KINDS, hostile_inputs
from rodocp.sim import Simulator


def test_tensions_jumping_every_step_do_not_stop_the_paper_dynamics_3_segment_rod():
    # before the relaxation start: 10 of 10 such runs stopped at step 2-4
    robot = rodocp.load_robot("tendon_3seg", dynamics="paper")
    sim = Simulator(robot)
    sim.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        sim.step(rng.uniform(0.0, 8.0, robot.num_tendons))
        assert sim.last_stats.substeps == 0  # the BDF-α step itself, not a fallback
    assert sim.step_count == 20 and np.all(np.isfinite(sim.positions))


def test_the_relaxation_start_solves_the_same_step_as_the_extrapolation():
    # where both converge they give the same step (the start is not the answer)
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    sim = Simulator(robot)
    sim.reset()
    sim.step([3.0, 0.0, 1.0])
    st = sim.save_state()
    guess = sim._predict(st, np.array([3.2, 0.0, 1.1]))
    sim.step([3.2, 0.0, 1.1], guess=guess)
    assert sim.last_stats.start == "guess"
    from_guess = sim.positions
    sim.restore_state(st)
    sim.step([3.2, 0.0, 1.1])
    assert sim.last_stats.start == "relaxation"
    np.testing.assert_allclose(sim.positions, from_guess, atol=1e-9)


def test_hostile_input_kinds():
    robot = rodocp.load_robot("tendon_2seg")
    rng = np.random.default_rng(1)
    for kind in HOSTILE_KINDS:
        reset, u = hostile_inputs(kind, robot, rng, 10, u_max=8.0)
        assert reset.shape == (6,) and u.shape == (10, 6)
        assert np.all((u >= 0.0) & (u <= 8.0))
    loaded = set()
    for _ in range(20):
        _, u = hostile_inputs("segment-max", robot, rng, 10)
        assert np.all(u[5:] == 0.0) and sorted(np.unique(u[0])) == [0.0, 8.0]
        on = np.flatnonzero(u[0])
        # one or two tendons of one segment: their moments do not cancel
        segments = {k for k, sl in enumerate(robot.tension_slices())
                    for i in on if sl.start <= i < sl.stop}
        assert len(on) in (1, 2) and len(segments) == 1
        loaded.add(len(on))
    assert loaded == {1, 2}
    with pytest.raises(ValueError, match="unknown input kind 'chirp'; allowed: random"):
        hostile_inputs("chirp", robot, rng, 10)


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["full", "paper"])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("kind", HOSTILE_KINDS)
def test_every_hostile_kind_on_every_robot(n, dynamics, kind):
    # every step is taken, and solves its residual at the tensions applied (not only finite)
    robot = rodocp.load_robot(f"tendon_{n}seg", dynamics=dynamics)
    sim = Simulator(robot)
    k = HOSTILE_KINDS.index(kind)
    for run in range(3):
        reset, tensions = hostile_inputs(kind, robot, np.random.default_rng([7, k, run]), 40)
        sim.reset(reset)
        for u in tensions:
            sim.advance(u)
            assert sim.step_residual(u) <= 1e3 * sim.newton.tol
        assert np.all(np.isfinite(sim.positions))


def test_a_hostile_run_solves_every_step_at_its_applied_tensions():
    # the default suite's counterpart of the battery above: 2-segment full-physics bang-bang,
    # where the fallbacks run (sub-steps included)
    robot = rodocp.load_robot("tendon_2seg")
    sim = Simulator(robot)
    reset, tensions = hostile_inputs("bang-bang", robot, np.random.default_rng([7, 1, 0]), 25)
    sim.reset(reset)
    fallbacks = 0
    for u in tensions:
        sim.advance(u)
        fallbacks += sim.last_stats.retried
        assert sim.step_residual(u) <= 1e3 * sim.newton.tol
    assert fallbacks > 0


REFERENCE = Path(__file__).parent / "data" / "ramp_hold_reference.json"


@pytest.mark.parametrize("case", ["tendon_1seg_full_3", "tendon_1seg_paper_3",
                                  "tendon_3seg_paper_5", "tendon_3seg_full_5"])
def test_ramp_and_hold_trajectories_equal_those_of_the_earlier_simulator(case):
    # every 25th node after 50, 100, …, 250 steps of the data sets' trajectory (seed 0), as
    # the simulator before the relaxation start and the compression start computed them
    # (tools/ramp_hold_reference.py on commit d997328): the new starts change Newton's path,
    # not the steps it solves
    reference = json.loads(REFERENCE.read_text())[case]
    name, dynamics, index = case.rsplit("_", 2)
    robot = rodocp.load_robot(name, dynamics=dynamics)
    sim = Simulator(robot)
    schedule = CollectionSettings().schedule(robot.num_tendons, int(index))
    sim.reset()
    for k in range(250):
        sim.advance(schedule.tension(k))
        if str(k + 1) in reference:
            np.testing.assert_allclose(sim.positions[::25], reference[str(k + 1)], atol=1e-7,
                                       err_msg=f"{case}, step {k + 1}")
