"""The table of controllers: one entry per controller, serving ``rodocp control``, ``rodocp
compare``, the studies and every results file.

An entry (:class:`ControllerEntry`) holds the controller's short name (the command line's), its
long name (the results tables'), its settings (a frozen dataclass that checks itself in
``__post_init__`` and describes itself), what it is built from and its factory. Every
model-based controller is built from the **nominal** robot (NMPC, RTI, quasi-static, and the
open loop, whose tensions are the nominal robot's inverse statics of the target); a
data-driven one from its model of the **true** robot's data; the oracle holds the true robot's
own target tensions. A new controller is one entry of :data:`CONTROLLERS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from rodocp.compare.settings import RECOLLECTION_SETTINGS, STRAIN_MODEL_SETTINGS
from rodocp.robot import Robot

__all__ = ["KoopmanMPCSettings", "PredictiveSettings", "NMPCSettings", "RTISettings",
           "IpoptSettings", "CalibratedRTISettings", "OracleRTISettings", "StrainRTISettings",
           "OptimumSettings", "OracleOptimumSettings", "QuasiStaticSettings", "HoldSettings",
           "ControllerEntry",
           "CONTROLLERS", "ALIASES", "DEFAULT_CONTROLLERS", "MPC_SETTINGS", "NMPC_SETTINGS",
           "RTI_SETTINGS", "RTI_SHORT_SETTINGS", "RTI_MULTI_SETTINGS", "RTI_VARIANTS",
           "OFFSET_FREE_GAIN", "OBSERVER_GAIN", "STRAIN_MODEL_SETTINGS", "STRAIN_RTI_SETTINGS",
           "entry", "make_controller", "resolve_controllers", "settings_record", "short_name"]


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

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive_int("nodes_per_segment", self.nodes_per_segment)

    def _problem(self) -> str:
        return f"{self.nodes_per_segment}-node/segment rod model, {self._horizon()}"


@dataclass(frozen=True)
class RTISettings(NMPCSettings):
    """The real-time iteration (:class:`rodocp.control.RealTimeNMPC`): one QP per re-plan."""

    refresh: int = 1
    """Re-plans per refresh of the sensitivities (multi-level RTI)."""
    solver: str = "osqp"
    """The QP solver (:data:`rodocp.control.rti.QP_SOLVERS`)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive_int("refresh", self.refresh)

    def kwargs(self) -> dict:
        out = super().kwargs()
        for name, default in (("refresh", 1), ("solver", "osqp")):
            if out[name] == default:  # as the committed runs passed them: not at all
                del out[name]
        return out

    def describe(self) -> str:
        refresh = (f"sensitivities every {self.refresh} re-plans" if self.refresh > 1
                   else "sensitivities at every re-plan")
        return (f"NMPC by the real-time iteration (one Gauss–Newton QP per re-plan, "
                f"{self.solver}, {refresh}) on the nominal {self._problem()}")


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


def _koopman(s: KoopmanMPCSettings, nominal, plant, target, model):
    from rodocp.control import LinearMPC

    return LinearMPC(model, **s.kwargs())


def _rti(s: RTISettings, nominal, plant, target, model):
    from rodocp.control import RealTimeNMPC

    return RealTimeNMPC(nominal, **s.kwargs())


def _calibrated_rti(s: RTISettings, nominal, plant, target, model):
    from rodocp.control import RealTimeNMPC

    return RealTimeNMPC(model, **s.kwargs())  # the model: the calibrated robot


def _oracle_rti(s: RTISettings, nominal, plant, target, model):
    from rodocp.control import RealTimeNMPC

    return RealTimeNMPC(plant, **s.kwargs())  # the true robot: an oracle


def _ipopt(s: IpoptSettings, nominal, plant, target, model):
    from rodocp.control.nmpc import NonlinearMPC

    return NonlinearMPC(nominal, **s.kwargs())


def _strain_rti(s: StrainRTISettings, nominal, plant, target, model):
    from rodocp.learned import StrainRTI

    return StrainRTI(model, **s.kwargs())


def _optimum(s: OptimumSettings, nominal, plant, target, model):
    from rodocp.control.optimum import OptimalPlan

    return OptimalPlan(plant if isinstance(s, OracleOptimumSettings) else nominal,
                       **s.kwargs())


def _quasi_static(s: QuasiStaticSettings, nominal, plant, target, model):
    from rodocp.control import QuasiStaticController

    return QuasiStaticController(nominal, **s.kwargs())


def _hold(s: HoldSettings, nominal, plant, target, model):
    from rodocp.control import TargetTensions
    from rodocp.control.quasi_static import inverse_statics

    if s.oracle:
        return TargetTensions(plant.num_tendons)
    u, _ = inverse_statics(nominal, target.points)
    return TargetTensions(nominal.num_tendons, u)


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of the table."""

    short: str
    """Its command-line name."""
    name: str
    """Its long name (the results tables')."""
    settings: Any
    """Its settings (a frozen dataclass with ``kwargs()`` and ``describe()``)."""
    factory: Callable = field(repr=False, compare=False)
    """``factory(settings, nominal, plant, target, model)`` builds it for one run."""
    data_driven: bool = False
    """Built from a model of the true robot's data."""
    oracle: bool = False
    """Knows the true robot (no real controller does)."""
    model: str | None = None
    """The kind of model a data-driven controller needs (``"koopman"`` or a kind of
    :data:`~rodocp.compare.data.STRAIN_KINDS`)."""
    needs_target: bool = False
    """Built for its run's target (the open loop)."""

    @property
    def description(self) -> str:
        """What the controller is: its model, horizon, nodes and solver, from its settings."""
        return self.settings.describe().replace("{robot}", "nominal")

    def build(self, nominal: Robot, plant: Robot, target, model=None, settings=None):
        """The controller for one run (``settings`` replace the entry's)."""
        if self.data_driven and model is None:
            raise ValueError(f"{self.name!r} needs the true robot's {self.model} model")
        return self.factory(settings or self.settings, nominal, plant, target, model)

    def record(self) -> dict:
        """What a results file says of it."""
        return {"short": self.short, "data_driven": self.data_driven, "oracle": self.oracle,
                "description": self.description, "settings": asdict(self.settings)}


OFFSET_FREE_GAIN = 0.03
"""Gain β of the offset-free Koopman MPC's integral action (``LinearMPC(integral=β)``). Tried:
0.01, 0.03, 0.1 on 1 segment (5 targets of true robot 0: 4.7, 0.42, 2.4 mm median final RMS)
and 0.03, 0.06 on 2 segments (4 targets: 1.3, 0.96 mm); those targets are among the
control-quality study's, so its figures are tuned in-sample (the docs say so)."""
OBSERVER_GAIN = 0.02
"""Gain of the input-disturbance observer (``LinearMPC(offset_free=β)``)."""
_KOOPMAN = KoopmanMPCSettings()
"""Chosen on tuning targets (seeds 1000–1002, disjoint from the studies') of the 1- and
2-segment robots; see the module docstring of rodocp.control.linear_mpc."""
_RTI = RTISettings()
_STRAIN_RTI = StrainRTISettings()
"""StrainRTI's QP by OSQP, as in the committed learned-control results (StrainRTI's default,
DAQP, solves the same QP exactly, 2e-5 N from OSQP's solutions, in a twentieth of the time:
``benchmarks/learned_rti.py`` times both and gives their closed loops' errors)."""

KOOPMAN = "Koopman MPC"
OFFSET_FREE = "offset-free Koopman MPC"
OBSERVER = "Koopman MPC, input-disturbance observer"
NMPC = "NMPC (IPOPT), 5 nodes/segment"
RTI = "NMPC, RTI, 5 nodes/segment"
RTI_SHORT = "NMPC, RTI, 3 nodes/segment, 0.3 s horizon, qpOASES"
RTI_MULTI = "NMPC, RTI, 5 nodes/segment, refresh 3"
RTI_CALIBRATED = "NMPC, RTI (refresh 3) on the calibrated robot"
RTI_ORACLE = "NMPC, RTI (refresh 3) on the true robot (oracle)"
STRAIN_RTI = "learned strain model, RTI"
STRAIN_DAGGER = "learned strain model, closed-loop data, RTI"
QUASI_STATIC = "quasi-static"
OPTIMUM = "optimum: open-loop plan over the window"
OPTIMUM_ORACLE = "optimum on the true robot (oracle)"
OPEN_LOOP = "open loop"
ORACLE = "oracle: true target tensions"

_ENTRIES = [
    ControllerEntry("koopman", KOOPMAN, _KOOPMAN, _koopman, data_driven=True, model="koopman"),
    ControllerEntry("offset-free", OFFSET_FREE, replace(_KOOPMAN, integral=OFFSET_FREE_GAIN),
                    _koopman, data_driven=True, model="koopman"),
    ControllerEntry("observer", OBSERVER, replace(_KOOPMAN, offset_free=OBSERVER_GAIN),
                    _koopman, data_driven=True, model="koopman"),
    ControllerEntry("strain-rti", STRAIN_RTI, _STRAIN_RTI, _strain_rti, data_driven=True,
                    model="strain"),
    ControllerEntry("strain-dagger", STRAIN_DAGGER, _STRAIN_RTI, _strain_rti, data_driven=True,
                    model="strain-dagger"),
    ControllerEntry("nmpc-ipopt", NMPC, IpoptSettings(), _ipopt),
    ControllerEntry("rti", RTI, _RTI, _rti),
    ControllerEntry("rti-short", RTI_SHORT,
                    replace(_RTI, horizon=15, nodes_per_segment=3, solver="qpoases"), _rti),
    ControllerEntry("nmpc", RTI_MULTI, replace(_RTI, refresh=3), _rti),
    ControllerEntry("nmpc-calibrated", RTI_CALIBRATED, CalibratedRTISettings(refresh=3),
                    _calibrated_rti, data_driven=True, model="calibrated"),
    ControllerEntry("nmpc-oracle", RTI_ORACLE, OracleRTISettings(refresh=3), _oracle_rti,
                    oracle=True),
    ControllerEntry("optimum", OPTIMUM, OptimumSettings(), _optimum),
    ControllerEntry("optimum-oracle", OPTIMUM_ORACLE, OracleOptimumSettings(), _optimum,
                    oracle=True),
    ControllerEntry("quasi-static", QUASI_STATIC, QuasiStaticSettings(), _quasi_static),
    ControllerEntry("open-loop", OPEN_LOOP, HoldSettings(), _hold, needs_target=True),
    ControllerEntry("oracle", ORACLE, HoldSettings(oracle=True), _hold, oracle=True),
]
CONTROLLERS: dict[str, ControllerEntry] = {e.name: e for e in _ENTRIES}
"""The controllers, by long name."""
ALIASES: dict[str, str] = {e.short: e.name for e in _ENTRIES}
"""Command-line names of the controllers: ``nmpc`` is the refresh-3 real-time iteration, the
NMPC users meet first; ``nmpc-ipopt`` solves the same problem by IPOPT."""
DEFAULT_CONTROLLERS = ("koopman", "offset-free", "nmpc", "open-loop", "oracle")
"""What ``rodocp compare`` runs unless told otherwise: the data-driven controllers, the NMPC
and the two feed-forward baselines (the quasi-static controller and IPOPT cost one IPOPT solve
per step: ask for them with ``--controllers``)."""

# the settings as keyword dictionaries, for the studies and benchmarks that pass them on
MPC_SETTINGS = {k: v for k, v in CONTROLLERS[KOOPMAN].settings.kwargs().items()
                if k in ("horizon", "blocks", "r", "u_max")}
"""The Koopman MPC's horizon, blocks, r and u_max (:class:`KoopmanMPCSettings`)."""
NMPC_SETTINGS = {k: v for k, v in CONTROLLERS[NMPC].settings.kwargs().items()
                 if k != "nodes_per_segment"}
"""NonlinearMPC's problem: 0.5 s horizon of 0.02 s steps in blocks 1, 1, 1, 1, 1, 5, 5, 5, 5,
``|Δu| ≤ 1`` N per step, r = 30, and IPOPT's 10 iterations."""
RTI_SETTINGS = {k: v for k, v in NMPC_SETTINGS.items() if k != "max_iter"}
"""The real-time iteration's problem (the NMPC's), one QP per re-plan (OSQP)."""
RTI_SHORT_SETTINGS = CONTROLLERS[RTI_SHORT].settings.kwargs()
"""A smaller real-time iteration: a 3-node model, 15 prediction steps (0.3 s), qpOASES."""
RTI_MULTI_SETTINGS = dict(RTI_SETTINGS, refresh=3)
"""The multi-level real-time iteration (issue #29): sensitivities every 3 re-plans."""
RTI_VARIANTS = {name: CONTROLLERS[name].settings.kwargs() for name in (RTI, RTI_SHORT, RTI_MULTI)}
"""``RealTimeNMPC``'s arguments (besides the robot) of every real-time iteration named here."""
STRAIN_RTI_SETTINGS = _STRAIN_RTI.kwargs()
""":class:`rodocp.learned.controller.StrainRTI`'s arguments in a comparison."""


def entry(name: str) -> ControllerEntry:
    """The entry of a short or long controller name.

    Raises
    ------
    ValueError
        For an unknown name, listing the known short names.
    """
    long = ALIASES.get(name, name)
    if long not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(ALIASES)}")
    return CONTROLLERS[long]


def resolve_controllers(text: str | list[str]) -> list[str]:
    """Long names of a comma-separated list (or list) of short or long controller names.

    Raises
    ------
    ValueError
        For an unknown or repeated name, or an empty list.
    """
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else list(text)
    out = []
    for name in names:
        if not name:
            continue
        long = entry(name).name
        if long in out:
            raise ValueError(f"controller {name!r} is listed twice")
        out.append(long)
    if not out:
        raise ValueError("no controller given")
    return out


def short_name(name: str) -> str:
    """The command-line name of a controller (its long name when it has none)."""
    return CONTROLLERS[name].short if name in CONTROLLERS else name


def make_controller(name: str, nominal: Robot, plant: Robot, target, model=None):
    """A controller for one run (see :data:`CONTROLLERS` for what each is built from).

    Parameters
    ----------
    name
        A long or short name of :data:`CONTROLLERS`.
    nominal, plant
        The nominal robot (what the model-based controllers know) and the true robot.
    target
        The run's target (the open loop is made for it).
    model
        The true robot's model (:func:`rodocp.compare.data.ensure_true_model`) of the kind
        the data-driven controller names.
    """
    return entry(name).build(nominal, plant, target, model)


def settings_record(trajectories: int) -> dict:
    """The comparison's settings, as recorded in every results file."""
    from rodocp.compare.settings import DATA_STEPS, KOOPMAN_MODEL_SETTINGS
    from rodocp.compare.world import DT, POINTS_PER_SEGMENT, TRUE_ROBOTS

    return {"true_robots": TRUE_ROBOTS, "points_per_segment": POINTS_PER_SEGMENT, "dt": DT,
            "data": {"trajectories": trajectories, "steps": DATA_STEPS},
            "koopman_model": KOOPMAN_MODEL_SETTINGS,
            "koopman_mpc": MPC_SETTINGS,
            "integral_gain": OFFSET_FREE_GAIN, "observer_gain": OBSERVER_GAIN,
            "nmpc": NMPC_SETTINGS, "rti": RTI_SETTINGS,
            "strain_model": STRAIN_MODEL_SETTINGS, "strain_rti": STRAIN_RTI_SETTINGS,
            "recollection": RECOLLECTION_SETTINGS,
            "rti_short": RTI_SHORT_SETTINGS,
            "controllers": {n: e.record() for n, e in CONTROLLERS.items()}}
