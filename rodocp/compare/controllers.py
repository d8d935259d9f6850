"""The table of controllers: one entry per controller, serving ``rodocp control``, ``rodocp
compare``, the studies and every results file.

An entry (:class:`ControllerEntry`) holds the controller's short name (the command line's), its
long name (the results tables'), its settings (a frozen dataclass of
:mod:`rodocp.compare.controller_settings` that checks itself in ``__post_init__`` and describes
itself), what it is built from and its factory. Every
model-based controller is built from the **nominal** robot (NMPC, RTI, quasi-static, and the
open loop, whose tensions are the nominal robot's inverse statics of the target); a
data-driven one from its model of the **true** robot's data; the oracle holds the true robot's
own target tensions. A new controller is one entry of :data:`CONTROLLERS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from rodocp.compare.controller_settings import (
    CalibratedRTISettings,
    HoldSettings,
    IpoptSettings,
    KoopmanMPCSettings,
    MechanicalStrainRTISettings,
    OptimumSettings,
    OracleOptimumSettings,
    OracleRTISettings,
    QuasiStaticSettings,
    RTISettings,
    StrainRTISettings,
)
from rodocp.compare.settings import (
    MECHANICAL_MODEL_SETTINGS,
    RECOLLECTION_SETTINGS,
    STRAIN_MODEL_SETTINGS,
)
from rodocp.robot import Robot

__all__ = ["ControllerEntry", "CONTROLLERS", "ALIASES", "DEFAULT_CONTROLLERS", "MPC_SETTINGS",
           "NMPC_SETTINGS", "RTI_SETTINGS", "RTI_SHORT_SETTINGS", "RTI_MULTI_SETTINGS",
           "RTI_VARIANTS", "OFFSET_FREE_GAIN", "OBSERVER_GAIN", "STRAIN_MODEL_SETTINGS",
           "STRAIN_RTI_SETTINGS", "entry", "make_controller", "resolve_controllers",
           "settings_record", "short_name"]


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
STRAIN_MECHANICAL = "mechanical strain model, RTI"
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
    ControllerEntry("strain-mechanical", STRAIN_MECHANICAL, MechanicalStrainRTISettings(),
                    _strain_rti, data_driven=True, model="strain-mechanical"),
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
"""The Koopman MPC's horizon, blocks, r and u_max
(:class:`~rodocp.compare.controller_settings.KoopmanMPCSettings`)."""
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
            "mechanical_strain_model": MECHANICAL_MODEL_SETTINGS,
            "rti_short": RTI_SHORT_SETTINGS,
            "controllers": {n: e.record() for n, e in CONTROLLERS.items()}}
