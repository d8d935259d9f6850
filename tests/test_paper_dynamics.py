"""The paper's rod dynamics (no translational inertia) against the full physics and statics."""

import numpy as np
import pytest

import rodocp
from rodocp.collect import CollectionSettings, collect
from rodocp.control import TargetTensions, random_target, run_closed_loop
from rodocp.data import RampHoldSchedule
from rodocp.dataset import DatasetError, TrajectoryDataset
from rodocp.koopman import KoopmanModel, Lifting
from rodocp.robot import RobotDefinitionError, robot_from_dict


def one_segment(dynamics: str) -> rodocp.Robot:
    return rodocp.load_robot("tendon_1seg", dynamics=dynamics)


def test_option_in_toml_python_api_and_hash():
    full, paper = one_segment("full"), one_segment("paper")
    assert (full.translational_inertia, paper.translational_inertia) == (True, False)
    assert (full.dynamics, paper.dynamics) == ("full", "paper")
    assert full.spec_hash() != paper.spec_hash()
    assert paper.describe()["dynamics"] == {"translational_inertia": False}
    data = {"segments": [{"length": 1.0, "tendons": [{"offset": 0.04}]}],
            "dynamics": {"translational_inertia": False}}
    assert not robot_from_dict(data).translational_inertia
    assert rodocp.load_robot("tendon_1seg").dynamics == "full"  # the default
    assert paper.with_dynamics("full") == full


def test_shear_coupling_option_changes_the_dynamics_but_not_statics_or_old_hashes(monkeypatch):
    paper = one_segment("paper")
    dropped = paper.with_changes(shear_coupling=False)
    # robots that keep the term describe (and hash) as before the option existed
    assert "shear_coupling" not in paper.describe()["dynamics"]
    assert dropped.describe()["dynamics"]["shear_coupling"] is False
    assert dropped.spec_hash() != paper.spec_hash()
    assert dropped.for_statics().spec_hash() == paper.for_statics().spec_hash()
    data = {"segments": [{"length": 1.0, "tendons": [{"offset": 0.04}]}],
            "dynamics": {"translational_inertia": False, "shear_coupling": False}}
    assert robot_from_dict(data).shear_coupling is False
    with pytest.raises(RobotDefinitionError, match="shear_coupling = 'off'"):
        robot_from_dict(dict(data, dynamics={"shear_coupling": "off"}))
    # a tip force sideways makes the internal force non-tangent: then the term matters
    # (a 10-node copy, on the CasADi VM: its two topologies took 90-100 s to compile from a
    # cold cache, for three steps)
    from rodocp.control.nmpc import coarse_robot

    monkeypatch.setenv("RODOCP_NO_COMPILE", "1")
    load = {"tip_force": (0.05, 0.0, 0.0)}
    tips = []
    for robot in (coarse_robot(paper, 10).with_changes(**load),
                  coarse_robot(dropped, 10).with_changes(**load)):
        sim = rodocp.Simulator(robot)
        sim.reset()
        for _ in range(3):
            shape = sim.step([1.0, 0.0, 0.0])
        tips.append(shape.tip_position)
    assert np.linalg.norm(tips[0] - tips[1]) > 1e-4


@pytest.mark.parametrize("dynamics, match", [
    ({"translational_inertia": "no"}, "translational_inertia = 'no'.*true.*false"),
    ({"translational_inertia_": False}, "did you mean 'translational_inertia'"),
])
def test_bad_dynamics_table_is_rejected(dynamics, match):
    data = {"segments": [{"length": 1.0, "tendons": [{"offset": 0.04}]}], "dynamics": dynamics}
    with pytest.raises(RobotDefinitionError, match=match):
        robot_from_dict(data, "mine.toml")


def test_unknown_dynamics_name_is_rejected():
    with pytest.raises(RobotDefinitionError, match="unknown dynamics 'quasi'.*full.*paper"):
        rodocp.load_robot("tendon_1seg", dynamics="quasi")
    with pytest.raises(ValueError, match="allowed: full, paper"):
        one_segment("full").with_dynamics("fast")


def test_static_limit_equals_statics_and_the_shape_settles_within_a_few_steps():
    """A held tension step: the paper's model lands on its static shape (≤ 1e-9 m) and is
    within 1 mm after 5 steps of 0.01 s; the full physics is still swinging by decimetres."""
    tau = [5.0, 0.0, 1.0]
    static = rodocp.solve_statics(one_segment("paper"), tau)
    errors = {}
    for dynamics in ("paper", "full"):
        sim = rodocp.Simulator(one_segment(dynamics), dt=0.01)
        sim.reset()
        errors[dynamics] = [np.abs(sim.step(tau).positions - static.positions).max()
                            for _ in range(40)]
    assert errors["paper"][4] < 1e-3 and errors["paper"][-1] < 1e-9
    assert min(errors["full"][:10]) > 0.05 and errors["full"][-1] > 1e-3


def test_paper_dynamics_lags_the_tensions_by_the_kelvin_voigt_time():
    """Without translational inertia the curvature relaxes to the new static value over
    B/(EI) ≈ 3 ms: after one 10 ms step it has moved most (not all) of the way."""
    robot = one_segment("paper")
    sim = rodocp.Simulator(robot, dt=0.01)
    sim.reset()
    tip = sim.step([4.0, 0.0, 0.0]).tip_position
    static_tip = rodocp.solve_statics(robot, [4.0, 0.0, 0.0]).tip_position
    fraction = tip[0] / static_tip[0]
    assert 0.5 < fraction < 1.5 and abs(fraction - 1.0) > 1e-3


def test_data_and_models_of_the_two_dynamics_never_mix(tmp_path):
    paper, full = one_segment("paper"), one_segment("full")
    collect(paper, tmp_path / "p.zarr", CollectionSettings(trajectories=2, steps=10),
            progress=False)
    with pytest.raises(DatasetError, match="holds the paper dynamics.*full dynamics"):
        TrajectoryDataset(tmp_path / "p.zarr", full)
    ds = TrajectoryDataset(tmp_path / "p.zarr", paper)
    model = KoopmanModel.fit(ds, Lifting(1, 10, True, 2, "delta"), validation_fraction=0.0)
    assert model.provenance["dynamics"] == "paper" and "paper dynamics" in model.describe()
    model.check_robot(paper)
    with pytest.raises(ValueError, match="fitted on the paper dynamics.*--dynamics paper"):
        model.check_robot(full)
    from rodocp.control import LinearMPC

    with pytest.raises(ValueError, match="paper dynamics"):
        run_closed_loop(full, LinearMPC(model), random_target(full, 0), steps=2)
    sim = rodocp.Simulator(paper, dt=0.01)
    with pytest.raises(ValueError, match="simulator is of robot.*paper dynamics"):
        run_closed_loop(full, TargetTensions(3), random_target(full, 0), 2, simulator=sim)


def test_open_loop_target_tensions_land_on_the_target():
    """The quasi-static rod lands on the target when its own tensions are applied."""
    robot = one_segment("paper")
    for seed in range(3):
        res = run_closed_loop(robot, TargetTensions(3), random_target(robot, seed), steps=20)
        assert res.mse[-1] < 1e-12 * max(res.mse[0], 1e-300) + 1e-16


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_paper_robots_run_ramps_and_large_steps_without_failures(n):
    """20 ramp-and-hold trajectories and 20 steps from rest to U(0, 8) N tensions on every
    paper robot with the paper's dynamics: no simulation error, and every step lands on its
    static shape."""
    robot = rodocp.load_robot(f"tendon_{n}seg", dynamics="paper")
    sim = rodocp.Simulator(robot, dt=0.01)
    for seed in range(20):
        schedule = RampHoldSchedule(robot.num_tendons, seed=seed)
        sim.reset()
        for k in range(250):
            sim.step(schedule.tension(k))
    for seed in range(20):
        target = random_target(robot, seed)
        res = run_closed_loop(robot, TargetTensions(robot.num_tendons), target, steps=30,
                              simulator=sim)
        assert res.error is None and res.mse[-1] < 1e-10
