"""The window's optimal open-loop plan (issue #46): the reference every comparison's
controllers are given as a ratio to."""

from __future__ import annotations

import numpy as np
import pytest

import rodocp
from rodocp.compare import controllers as ctl
from rodocp.compare.summary import summarize
from rodocp.control import random_target, run_closed_loop
from rodocp.control.optimum import OptimalPlan


def test_the_plan_is_solved_once_to_convergence_and_played_without_feedback():
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    target = random_target(robot, 0)
    plan = OptimalPlan(robot, window_s=0.4, max_iter=100)
    with pytest.raises(RuntimeError, match="reset"):
        plan.control(None)
    res = run_closed_loop(robot, plan, target, 60)  # 0.6 s: the last 0.2 s hold the last block
    record = plan.run_record()
    assert record["plan_converged"] and record["plan_status"] == "Solve_Succeeded"
    assert record["plan_seconds"] > 0 and plan.cut_short == 0
    assert res.statuses[0] == "Solve_Succeeded" and set(res.statuses[1:]) == {"hold"}
    assert res.solves.size == 1  # one solve: the plan's
    np.testing.assert_array_equal(res.tensions[40:], np.tile(plan.plan[-1], (20, 1)))
    # the plan's model is the plant's here (paper's dynamics, no mismatch): it gets close
    assert res.final_rms_mm() < 0.05 * res.rms_mm[0]


def test_a_bad_window_is_refused():
    robot = rodocp.load_robot("tendon_1seg")
    with pytest.raises(ValueError, match="window_s must be a positive multiple"):
        OptimalPlan(robot, window_s=0.015)
    from rodocp.control.nmpc import NonlinearMPC

    with pytest.raises(ValueError, match="step_weights must be 25 numbers"):
        NonlinearMPC(robot, nodes_per_segment=5, step_weights=np.ones(3))


def _row(controller, finals, failed=()):
    return [{"robot": "r", "controller": controller, "seed": s, "error": None,
             "diagnosis": "did not" if s in failed else None, "final_rms_mm": x,
             "initial_mse": 1e-2, "final_mse": (1e-3 * x) ** 2, "settle_steps": None,
             "solves_seconds": [1e-3], "failed_solves": 0, "rms_mm": [x],
             "plan_converged": True} for s, x in enumerate(finals)]


def test_every_row_is_a_ratio_to_the_optimum_on_the_same_targets():
    runs = (_row(ctl.OPTIMUM, [1.0, 2.0, 4.0]) + _row(ctl.RTI_MULTI, [2.0, 2.0, 40.0])
            + _row(ctl.KOOPMAN, [3.0, 6.0, 8.0], failed=(2,)))
    table = summarize(runs, 0.0)["r"]
    assert table[ctl.RTI_MULTI]["reference"] == ctl.OPTIMUM
    assert table[ctl.RTI_MULTI]["ratio_to_optimum_median"] == pytest.approx(2.0)  # 2, 1, 10
    assert table[ctl.KOOPMAN]["ratio_to_optimum_median"] == pytest.approx(3.0)  # 3, 3, failed
    assert table[ctl.OPTIMUM]["ratio_to_optimum_median"] == 1.0
    # with the oracle's optimum too, the oracle is the reference (realistic scenario)
    both = runs + _row(ctl.OPTIMUM_ORACLE, [1.0, 1.0, 1.0])
    assert summarize(both, 0.0)["r"][ctl.RTI_MULTI]["reference"] == ctl.OPTIMUM_ORACLE


def test_the_optimum_is_one_entry_of_the_table_in_both_readings():
    nominal, oracle = ctl.entry("optimum"), ctl.entry("optimum-oracle")
    assert not nominal.oracle and oracle.oracle and not nominal.data_driven
    assert "on the nominal 5-node/segment rod model" in nominal.description
    assert "on the true robot's 5-node/segment rod model" in oracle.description
    assert "the last 0.2 s weighted 10×" in nominal.description


def test_the_oracle_nmpc_is_the_rti_on_the_true_robot():
    from rodocp.control.scenario import scenario

    nominal = rodocp.load_robot("tendon_1seg")
    plant = scenario("realistic", 1).true_robot(nominal)
    e = ctl.entry("nmpc-oracle")
    assert e.oracle and not e.data_driven and "true robot's" in e.description
    rti = e.build(nominal, plant, None)
    assert rti.robot.spec_hash() == plant.spec_hash()
