"""A fit that will not serve a controller warns, and a closed loop that did not control names
why (issue #27): checked on models and runs built by hand, where the cause is known."""

from __future__ import annotations

import numpy as np
import pytest

from rodocp.control.closed_loop import ClosedLoopResult
from rodocp.control.diagnosis import diagnose
from rodocp.control.targets import Measurement, Target
from rodocp.koopman import KoopmanModel, Lifting
from rodocp.koopman.quality import KoopmanFitWarning, fit_warnings, warn_about


def model_with_radius(rho: float, **provenance) -> KoopmanModel:
    lifting = Lifting(num_segments=1, points_per_segment=2, projection=False, delays=0,
                      input="u")
    n = lifting.state_dim
    K = np.hstack([rho * np.eye(n), np.zeros((n, 3))])
    return KoopmanModel.from_coefficients(lifting, K, provenance)


def test_an_unstable_model_warns_with_its_growth_and_what_to_do():
    texts = fit_warnings(model_with_radius(1.05, snapshots=10_000, regressors=21))
    assert len(texts) == 1
    assert "spectral radius 1.05" in texts[0] and "more trajectories" in texts[0]
    assert "18.7×" in texts[0]  # 1.05 ** 60, the default horizon
    # the paper's models: ρ slightly above 1 from the Δu integrators, 1.1× over 60 steps
    assert fit_warnings(model_with_radius(1.0017, snapshots=10_000, regressors=21)) == []


def test_few_data_and_a_model_worse_than_persistence_warn():
    val = {"horizon": 60, "rmse_m": 0.02, "rmse_mean_m": 0.01, "persistence_rmse_m": 0.01}
    texts = fit_warnings(model_with_radius(0.9, snapshots=100, regressors=21,
                                           multistep_validation=val))
    assert any(t.startswith("few data: 100 snapshots for 21 regressors") for t in texts)
    assert any("worse than holding the last shape (20 mm RMS against 10 mm)" in t
               for t in texts)
    with pytest.warns(KoopmanFitWarning, match="few data"):
        warn_about(model_with_radius(0.9, snapshots=100, regressors=21))


class _Controller:
    def __init__(self, model=None, horizon=60):
        self.model, self.horizon = model, horizon


def run_result(failed: int, steps: int = 20, final_mse: float = 1e-4) -> ClosedLoopResult:
    statuses = ["infeasible"] * failed + ["solved"] * (steps - failed)
    target = Target(Measurement(np.zeros((2, 3)), np.zeros((1, 3)), np.eye(3)[None]),
                    tensions=np.zeros(3))
    return ClosedLoopResult(
        mse=np.r_[1e-2, np.full(steps, final_mse)], tensions=np.zeros((steps, 3)),
        solve_seconds=np.zeros(steps), sim_seconds=np.zeros(steps), failed_solves=failed,
        points=np.zeros((steps + 1, 2, 3)), target=target, dt=0.01, statuses=statuses,
        succeeded=[s == "solved" for s in statuses])


def test_a_run_whose_solves_fail_names_the_diverging_model():
    cause = diagnose(_Controller(model_with_radius(5.99)), run_result(failed=20))
    assert cause.startswith("20 of 20 solves failed: the model's predictions diverge")
    assert "spectral radius 5.99" in cause


def test_a_run_whose_solves_fail_names_the_solver_status_and_a_good_run_passes():
    cause = diagnose(_Controller(model_with_radius(0.9)), run_result(failed=15))
    assert "'infeasible' 15 times" in cause
    assert diagnose(_Controller(model_with_radius(0.9)), run_result(failed=2)) is None
    worse = diagnose(_Controller(), run_result(failed=0, final_mse=0.05))
    assert worse.startswith("the shape ended farther from the target than it started")
