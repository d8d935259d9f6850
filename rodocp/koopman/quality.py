"""How good a fitted Koopman model is, and warnings a user must see before controlling with it.

A one-step residual says little about a model that a predictive controller rolls out over its
horizon: on few data the smallest L1 weight fits one step best and gives a model whose
predictions grow without bound (measured: spectral radius 5.99 on 43 trajectories of a new
2-segment robot, after which every MPC solve failed). So the fit is judged where it is used:

* the **multi-step validation error**: open-loop predictions of held-out trajectories over a
  horizon (the Koopman MPC's, 60 steps, by default), as an RMS distance in metres, against
  **persistence** (the shape held at its last measurement), the predictor that needs no model;
* the **spectral radius** of A: the rod is damped, so a model with ρ(A) > 1 predicts motion
  that grows where the robot's decays (called unstable when ρ(A)^H > :data:`GROWTH_LIMIT`);
* the **amount of data** against the number of regressors.
"""

from __future__ import annotations

import warnings

import numpy as np

from rodocp.koopman.evaluation import prediction_errors

__all__ = ["KoopmanFitWarning", "multistep_validation", "fit_warnings", "diverges", "growth",
           "warn_about", "GROWTH_LIMIT", "SNAPSHOTS_PER_REGRESSOR", "SELECTION_HORIZON"]

SELECTION_HORIZON = 60
"""Default horizon of the multi-step validation (steps): that of ``rodocp control``'s
Koopman MPC."""
SNAPSHOTS_PER_REGRESSOR = 10
"""Fewer snapshots per regressor (lifted state plus inputs) than this draw a warning: a
regression needs several independent samples per coefficient of each row."""
GROWTH_LIMIT = 10.0
"""A model whose slowest mode grows more than this factor over the horizon (ρ(A)^H) is called
unstable. The paper's least-squares models have ρ(A) = 1.0006–1.0017 (a Δu model carries the
tensions as integrators, whose fitted eigenvalues land near 1): 1.1× over 60 steps; the demo's
60-trajectory 2-segment model 1.017 (2.7×); all control well. A new 1-segment robot's
54-trajectory model had 1.09 (230×) and the starved model of issue #27 5.99."""


class KoopmanFitWarning(UserWarning):
    """The fitted model is unlikely to serve a controller (see :func:`fit_warnings`)."""


def multistep_validation(model, dataset, indices, horizon: int = SELECTION_HORIZON) -> dict:
    """Open-loop prediction error of ``model`` on the trajectories ``indices`` of ``dataset``.

    Returns
    -------
    dict
        ``horizon`` (steps, capped at the trajectories' length), ``rmse_m`` (RMS point distance
        at the horizon, m), ``rmse_mean_m`` (over the horizon) and ``persistence_rmse_m`` (the
        shape held at the prediction's start, at the horizon).
    """
    indices = [int(i) for i in indices]
    steps = int(dataset.settings["steps"])
    horizon = int(min(horizon, steps - model.lifting.delays - 1))
    if horizon < 1:
        raise ValueError(f"trajectories of {steps} steps leave no horizon to validate on")
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging model's predictions
        err, _ = prediction_errors(model, dataset, horizon, indices=indices)
    d = model.lifting.delays
    held = []
    for i in indices:
        points = dataset.trajectory(i)["points"]
        start, end = points[d], points[d + horizon]
        held.append(np.mean(np.sum((end - start) ** 2, axis=-1)))
    final = err[:, -1]
    return {"horizon": horizon,
            "rmse_m": float(np.sqrt(np.mean(final))) if np.all(np.isfinite(final)) else np.inf,
            "rmse_mean_m": (float(np.sqrt(np.mean(err))) if np.all(np.isfinite(err))
                            else np.inf),
            "persistence_rmse_m": float(np.sqrt(np.mean(held)))}


def fit_warnings(model) -> list[str]:
    """What is wrong with a fitted model for control, each with what to do (empty: nothing).

    Reads the model's provenance (as :meth:`rodocp.koopman.model.KoopmanModel.fit` records
    it): the spectral radius, the snapshots and regressors, and the multi-step validation when
    there was one.
    """
    p = model.provenance
    horizon = p.get("multistep_validation", {}).get("horizon", SELECTION_HORIZON)
    remedy = "collect more trajectories, raise --alpha (LASSO), or use fewer --delays"
    out = []
    rho = model.spectral_radius()
    if diverges(rho, horizon):
        out.append(f"the model is unstable: spectral radius {rho:.3g} > 1, so its predictions "
                   f"grow by up to {growth(rho, horizon)} over {horizon} steps where the damped "
                   f"rod's motion decays; {remedy}")
    snapshots, regressors = p.get("snapshots"), p.get("regressors")
    if snapshots is not None and regressors and snapshots < SNAPSHOTS_PER_REGRESSOR * regressors:
        out.append(f"few data: {snapshots} snapshots for {regressors} regressors (fewer than "
                   f"{SNAPSHOTS_PER_REGRESSOR} per regressor); collect more trajectories or "
                   f"use fewer --delays")
    val = p.get("multistep_validation")
    if val and not val["rmse_m"] < val["persistence_rmse_m"]:
        out.append(f"on the held-out trajectories the model predicts {val['horizon']} steps "
                   f"ahead worse than holding the last shape ({1e3 * val['rmse_m']:.3g} mm RMS "
                   f"against {1e3 * val['persistence_rmse_m']:.3g} mm); {remedy}")
    return out


def diverges(rho: float, horizon: int) -> bool:
    """Whether a model of spectral radius ``rho`` grows more than :data:`GROWTH_LIMIT` over
    ``horizon`` steps."""
    return horizon * np.log(max(rho, 1e-300)) > np.log(GROWTH_LIMIT)


def growth(rho: float, horizon: int) -> str:
    """ρ^H as text ("2.3e+02×")."""
    with np.errstate(over="ignore"):
        g = float(np.power(rho, horizon))
    return f"{g:.3g}×" if np.isfinite(g) else "more than 1e300×"


def warn_about(model) -> list[str]:
    """:func:`fit_warnings` issued as :class:`KoopmanFitWarning` (and returned)."""
    found = fit_warnings(model)
    for text in found:
        warnings.warn(text, KoopmanFitWarning, stacklevel=3)
    return found
