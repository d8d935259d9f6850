"""Why a closed loop failed, in one sentence a user can act on.

A controller whose solves fail holds its last input: the run then looks like a result (a
reduction of 1×, a real-time factor) although nothing was controlled. :func:`diagnose` names
the cause instead, from what the controller and the run can tell.
"""

from __future__ import annotations

from collections import Counter

from rodocp.control.closed_loop import ClosedLoopResult
from rodocp.koopman.quality import diverges, growth

__all__ = ["diagnose", "FAILED_FRACTION"]

FAILED_FRACTION = 0.5
"""A run in which at least this fraction of the solves failed did not control the robot."""


def diagnose(controller, result: ClosedLoopResult) -> str | None:
    """The cause of a failed closed loop, or None when the controller worked.

    A run failed when the simulation stopped, when at least :data:`FAILED_FRACTION` of the
    controller's solves failed (the held steps of a multi-rate controller do not count), when
    its prediction model stalled (held at its last converged state) at more than that
    fraction of the re-plans, or when the shape ended farther from the target than it started.
    """
    if result.error:
        return f"the simulation stopped: {result.error}"
    replans = result.replans
    stalls = result.counters.get("model_stalls") or 0
    if replans and stalls > FAILED_FRACTION * replans:
        return (f"the prediction model stalled at {stalls} of {replans} re-plans (no step "
                f"and no static equilibrium of the applied input converged): the controller "
                f"planned on a state it could not follow; try more nodes or a shorter "
                f"prediction step")
    if replans and result.failed_solves >= FAILED_FRACTION * replans:
        what = f"{result.failed_solves} of {replans} solves failed"
    elif result.reduction < 1.0:
        what = (f"the shape ended farther from the target than it started (MSE "
                f"{result.initial_mse:.3g} → {result.final_mse:.3g} m²)")
    else:
        return None
    model = getattr(controller, "model", None)
    horizon = getattr(controller, "horizon", None)
    if model is not None and hasattr(model, "spectral_radius") and horizon:
        rho = model.spectral_radius()
        if diverges(rho, horizon):
            return (f"{what}: the model's predictions diverge over the horizon (spectral "
                    f"radius {rho:.3g}: they grow by {growth(rho, horizon)} over {horizon} "
                    f"steps); refit it with more trajectories, a larger --alpha or fewer "
                    f"--delays")
    failures = [s for s, ok in zip(result.statuses, result.succeeded, strict=True)
                if not ok and s]
    status = Counter(failures).most_common(1)
    said = f" (the solver said {status[0][0]!r} {status[0][1]} times)" if status else ""
    return f"{what}{said}: the controller did not control the robot"
