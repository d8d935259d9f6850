"""The settings of the controllers of :mod:`rodocp.compare.controllers`: one frozen dataclass
per kind of controller, which checks its values in ``__post_init__``, gives the controller's
keyword arguments (``kwargs()``) and says what the controller is (``describe()``: model,
horizon, blocks, nodes, solver), so that a report explains itself from the settings that ran.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["KoopmanMPCSettings", "PredictiveSettings", "NMPCSettings", "RTISettings",
           "CalibratedRTISettings", "OracleRTISettings", "IpoptSettings", "StrainRTISettings",
           "OptimumSettings", "OracleOptimumSettings", "QuasiStaticSettings", "HoldSettings"]


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _positive_int(name: str, value: Any) -> None:
    _check(not isinstance(value, bool) and isinstance(value, int | np.integer) and value >= 1,
           f"{name} must be an integer >= 1, got {value!r}")


def _blocks_text(blocks, horizon: int, dt: float) -> str:
    if blocks == "auto":  # the NMPC's default blocking of its horizon
        from rodocp.control.nmpc import nmpc_blocks

        blocks = nmpc_blocks(int(horizon))
    if blocks is None:
        return "no move blocking"
    return f"move blocks {'/'.join(str(b) for b in blocks)}"


@dataclass(frozen=True)
class KoopmanMPCSettings:
    """Linear MPC on a Koopman model (:class:`rodocp.control.LinearMPC`)."""

    horizon: int = 60
    """Prediction steps of the model's 0.01 s."""
    blocks: tuple[int, ...] | str | None = (5, 5, 10, 20, 20)
    """Move-blocking lengths summing to the horizon, ``"auto"`` or None."""
    r: float = 300.0
    """Weight of the input moves Δu."""
    u_max: float = 8.0
    """Tension bound, N."""
    du_max: float | None = None
    """Bound on the input move per step, N (None: none)."""
    q: str = "weighted"
    """Shape-error weights: ``"weighted"`` (distal points more) or ``"identity"``."""
    integral: float | None = None
    """Gain of integral action on the measured shape error (offset-free), in (0, 1]."""
    offset_free: float | None = None
    """Gain of an input-disturbance observer (offset-free), in (0, 1]."""

    def __post_init__(self) -> None:
        _positive_int("horizon", self.horizon)
        _check(np.isfinite(self.r) and self.r >= 0, f"r must be a finite number >= 0, got "
                                                     f"{self.r!r}")
        _check(np.isfinite(self.u_max) and self.u_max > 0,
               f"u_max must be a positive number, got {self.u_max!r}")
        _check(self.q in ("weighted", "identity"),
               f"q must be 'weighted' or 'identity', got {self.q!r}")
        for name in ("integral", "offset_free"):
            gain = getattr(self, name)
            _check(gain is None or 0 < gain <= 1, f"{name} must be in (0, 1], got {gain!r}")
        _check(self.integral is None or self.offset_free is None,
               "give integral or offset_free, not both")

    def kwargs(self) -> dict:
        """The arguments of :class:`~rodocp.control.LinearMPC` (besides the model)."""
        out = {"horizon": self.horizon, "q": self.q, "r": self.r, "u_max": self.u_max,
               "blocks": list(self.blocks) if isinstance(self.blocks, tuple) else self.blocks}
        for name in ("du_max", "integral", "offset_free"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out

    def describe(self) -> str:
        extra = (f", integral action (gain {self.integral:g})" if self.integral else
                 f", input-disturbance observer (gain {self.offset_free:g})" if self.offset_free
                 else "")
        return (f"linear MPC (OSQP) on the true robot's Koopman model (projected Δu lifting, "
                f"2 delays, least squares), {self.horizon} × 0.01 s horizon "
                f"({self.horizon * 0.01:g} s), {_blocks_text(self.blocks, self.horizon, 0.01)}, "
                f"r = {self.r:g}, {self.q} Q{extra}")


@dataclass(frozen=True)
class PredictiveSettings:
    """The tracking problem of a model-predictive controller on a nonlinear model (the rod's
    or a learned one): its horizon, moves, weights and bounds."""

    dt: float = 0.02
    """Prediction and re-planning step, s (a multiple of the plant's 0.01 s)."""
    horizon: int = 25
    """Prediction steps."""
    blocks: tuple[int, ...] | str | None = "auto"
    """Move-blocking lengths summing to the horizon, ``"auto"`` or None."""
    du_max: float | None = 1.0
    """Bound on the input move per prediction step, N."""
    r: float = 30.0
    """Weight of the input moves."""
    q: str = "weighted"
    """Shape-error weights."""
    u_max: float = 8.0
    """Tension bound, N."""

    def __post_init__(self) -> None:
        _positive_int("horizon", self.horizon)
        _check(np.isfinite(self.dt) and self.dt > 0, f"dt must be > 0 s, got {self.dt!r}")
        _check(np.isfinite(self.r) and self.r >= 0,
               f"r must be a finite number >= 0, got {self.r!r}")
        _check(self.q in ("weighted", "identity"),
               f"q must be 'weighted' or 'identity', got {self.q!r}")

    def kwargs(self) -> dict:
        """The controller's keyword arguments (besides its robot or model)."""
        out = asdict(self)
        if out["u_max"] == 8.0:  # the controllers' default, as the committed runs passed it
            del out["u_max"]
        return out

    def _horizon(self) -> str:
        return (f"{self.horizon} × {self.dt:g} s horizon ({self.horizon * self.dt:g} s), "
                f"{_blocks_text(self.blocks, self.horizon, self.dt)}, r = {self.r:g}")


@dataclass(frozen=True)
class NMPCSettings(PredictiveSettings):
    """Nonlinear MPC on a coarse copy of the rod model (shared by the RTI and IPOPT)."""

    nodes_per_segment: int = 5
    """Spatial steps per segment of the prediction model."""
    terminal_seconds: float = 0.0
    """The terminal cost's tail, s (:mod:`rodocp.control.terminal`); 0: none."""
    estimator: str = "offset"
    """The state estimate (a name of :data:`rodocp.control.estimate.ESTIMATORS`)."""

    def __post_init__(self) -> None:
        from rodocp.control.estimate import ESTIMATORS

        super().__post_init__()
        _positive_int("nodes_per_segment", self.nodes_per_segment)
        _check(np.isfinite(self.terminal_seconds) and self.terminal_seconds >= 0,
               f"terminal_seconds must be a number >= 0, got {self.terminal_seconds!r}")
        _check(self.estimator in ESTIMATORS, f"estimator must be one of "
                                             f"{', '.join(ESTIMATORS)}, got {self.estimator!r}")

    def kwargs(self) -> dict:
        out = super().kwargs()
        # as the runs before them passed them: not at all
        for name, default in (("terminal_seconds", 0.0), ("estimator", "offset")):
            if out[name] == default:
                del out[name]
        return out

    def _problem(self) -> str:
        terminal = (f", terminal cost: {self.terminal_seconds:g} s of the held input on the "
                    f"model linearized at the target" if self.terminal_seconds else "")
        estimate = ("; its state corrected by a Kalman filter on its slowest modes"
                    if self.estimator == "modal-kalman" else "")
        return (f"{self.nodes_per_segment}-node/segment rod model, {self._horizon()}{terminal}"
                f"{estimate}")


@dataclass(frozen=True)
class RTISettings(NMPCSettings):
    """The real-time iteration (:class:`rodocp.control.RealTimeNMPC`): one QP per re-plan."""

    refresh: int = 1
    """Re-plans per refresh of the sensitivities (multi-level RTI)."""
    solver: str = "osqp"
    """The QP solver (:data:`rodocp.control.rti.QP_SOLVERS`)."""
    iterations: int = 1
    """Gauss–Newton QPs per re-plan (1: the real-time iteration)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive_int("refresh", self.refresh)
        _positive_int("iterations", self.iterations)

    def kwargs(self) -> dict:
        out = super().kwargs()
        for name, default in (("refresh", 1), ("solver", "osqp"), ("iterations", 1)):
            if out[name] == default:  # as the committed runs passed them: not at all
                del out[name]
        return out

    def describe(self) -> str:
        refresh = (f"sensitivities every {self.refresh} re-plans" if self.refresh > 1
                   else "sensitivities at every re-plan")
        qps = ("one Gauss–Newton QP per re-plan" if self.iterations == 1 else
               f"{self.iterations} Gauss–Newton QPs per re-plan")
        return (f"NMPC by the real-time iteration ({qps}, {self.solver}, {refresh}) on the "
                f"nominal {self._problem()}")


@dataclass(frozen=True)
class CalibratedRTISettings(RTISettings):
    """The RTI on the nominal robot calibrated on the true robot's data."""

    def describe(self) -> str:
        return (super().describe().replace("on the nominal", "on the calibrated") +
                " (the nominal robot's parameters fitted to the true robot's data: "
                "rodocp.calibrate, CALIBRATION_SETTINGS)")


@dataclass(frozen=True)
class OracleRTISettings(RTISettings):
    """The RTI on the true robot itself (an oracle: what a perfect calibration gives)."""

    def describe(self) -> str:
        return super().describe().replace("on the nominal", "on the true robot's") + \
            " (an oracle)"


@dataclass(frozen=True)
class IpoptSettings(NMPCSettings):
    """The NMPC solved by IPOPT (:class:`rodocp.control.NonlinearMPC`)."""

    max_iter: int = 10
    """IPOPT iterations per solve."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive_int("max_iter", self.max_iter)

    def describe(self) -> str:
        return (f"NMPC by IPOPT (at most {self.max_iter} iterations per re-plan) on the "
                f"nominal {self._problem()}")


@dataclass(frozen=True)
class StrainRTISettings(PredictiveSettings):
    """The RTI on a learned strain model (:class:`rodocp.learned.StrainRTI`)."""

    strain_disturbance_gain: float = 0.05
    """Gain of the offset-free estimate of the strain dynamics' disturbance, in [0, 1]."""
    solver: str = "osqp"
    """The QP solver."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check(0 <= self.strain_disturbance_gain <= 1,
               f"strain_disturbance_gain must be in [0, 1], got "
               f"{self.strain_disturbance_gain!r}")

    def describe(self) -> str:
        return (f"real-time iteration ({self.solver}) on the true robot's learned strain model "
                f"(ARX in 3 Legendre strain modes per direction, 8 + 8 lags, exact "
                f"kinematics; its state measured), {self._horizon()}; its design (measured "
                f"state, 8 lags, disturbance gain {self.strain_disturbance_gain:g}) was chosen "
                f"on evaluation targets 0–2, not on the tuning stream")


@dataclass(frozen=True)
class MechanicalStrainRTISettings(StrainRTISettings):
    """The RTI on the mechanical strain model (:class:`rodocp.learned.StrainRTI` on a
    :class:`rodocp.learned.mechanics.MechanicalStrainModel`)."""

    solver: str = "daqp"
    """The QP solver: DAQP solves the linear strain RTI's QP exactly, where OSQP stops 2e-5 N
    from it, and keeps the feedback within 2 ms on 2 segments (0.80 ms median against OSQP's
    2.40, ``benchmarks/learned_rti.py --name learned_rti_mechanical``; the closed loops end at
    the same errors)."""

    def describe(self) -> str:
        return (f"real-time iteration ({self.solver}) on the true robot's mechanical strain "
                f"model (Lagrangian inertia and centrifugal forces from the exact kinematics, "
                f"learned damping, stiffness and actuation; its state measured), "
                f"{self._horizon()}; its settings are the linear strain RTI's, its model's "
                f"chosen on the 2-segment tuning targets")


@dataclass(frozen=True)
class OptimumSettings:
    """The window's optimal open-loop plan (:class:`rodocp.control.optimum.OptimalPlan`)."""

    window_s: float = 2.0
    """The plan's length, s (the comparison's default 200 steps)."""
    nodes_per_segment: int = 5
    """Spatial steps per segment of the model it is solved on (the NMPC's)."""
    dt: float = 0.02
    """Its prediction step, s."""
    block: int = 5
    """Prediction steps per input block."""
    du_max: float | None = 1.0
    """Bound on the input move per prediction step, N."""
    r: float = 30.0
    """Weight of the input moves (the NMPC's)."""
    q: str = "weighted"
    """Shape-error weights."""
    u_max: float = 8.0
    """Tension bound, N."""
    final_s: float = 0.2
    """The last seconds of the window, weighted up ..."""
    final_weight: float = 10.0
    """... by this factor, so that the plan aims at the final error the tables report."""
    max_iter: int = 200
    """IPOPT's iterations for the one solve."""

    def __post_init__(self) -> None:
        _positive_int("nodes_per_segment", self.nodes_per_segment)
        _positive_int("block", self.block)
        _positive_int("max_iter", self.max_iter)

    def kwargs(self) -> dict:
        return asdict(self)

    def describe(self) -> str:
        steps = int(round(self.window_s / self.dt))
        return (f"the best open-loop plan over the whole {self.window_s:g} s window: IPOPT (at "
                f"most {self.max_iter} iterations, to convergence) on the {{robot}} "
                f"{self.nodes_per_segment}-node/segment rod model, {steps} × {self.dt:g} s in "
                f"blocks of {self.block}, r = {self.r:g}, the last {self.final_s:g} s weighted "
                f"{self.final_weight:g}×; solved once from rest and played with no feedback")


@dataclass(frozen=True)
class OracleOptimumSettings(OptimumSettings):
    """The optimal plan solved on the true robot (an oracle)."""

    def describe(self) -> str:
        return super().describe().replace("{robot}", "true robot's") + " (an oracle)"


@dataclass(frozen=True)
class QuasiStaticSettings:
    """Inverse statics by IPOPT at every step (:class:`rodocp.control.QuasiStaticController`)."""

    r: float = 1e-4
    """Weight of the tensions' change."""
    u_max: float = 8.0

    def __post_init__(self) -> None:
        _check(np.isfinite(self.r) and self.r >= 0,
               f"r must be a finite number >= 0, got {self.r!r}")

    def kwargs(self) -> dict:
        return {} if (self.r, self.u_max) == (1e-4, 8.0) else asdict(self)

    def describe(self) -> str:
        return ("inverse statics of the nominal robot by IPOPT at every step, feed-forward "
                "(it never reads the measurement)")


@dataclass(frozen=True)
class HoldSettings:
    """Tensions held from the first step (no settings)."""

    oracle: bool = False
    """The true robot's own target tensions (an oracle) instead of the nominal robot's inverse
    statics of the target."""

    def kwargs(self) -> dict:
        return {}

    def describe(self) -> str:
        return ("holds the true robot's own target tensions (an oracle: no real controller "
                "knows them)" if self.oracle else
                "holds the nominal robot's inverse statics of the target from the first step")
