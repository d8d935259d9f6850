"""The controllers of a comparison: what each is built from, by name.

Every model-based controller is built from the **nominal** robot (NMPC, RTI, quasi-static, and
the open loop, whose tensions are the nominal robot's inverse statics of the target); a
data-driven one from its Koopman model of the **true** robot's data; the oracle holds the true
robot's own target tensions. Each controller has a long name (the studies' results tables use
it) and a short one for the command line (:data:`ALIASES`).
"""

from __future__ import annotations

from dataclasses import dataclass

from rodocp.compare.settings import RECOLLECTION_SETTINGS, STRAIN_MODEL_SETTINGS
from rodocp.robot import Robot

__all__ = ["ControllerSpec", "CONTROLLERS", "ALIASES", "DEFAULT_CONTROLLERS", "MPC_SETTINGS",
           "NMPC_SETTINGS", "RTI_SETTINGS", "RTI_SHORT_SETTINGS", "RTI_MULTI_SETTINGS",
           "RTI_VARIANTS", "OFFSET_FREE_GAIN", "OBSERVER_GAIN", "STRAIN_MODEL_SETTINGS",
           "STRAIN_RTI_SETTINGS", "make_controller",
           "resolve_controllers", "settings_record"]

MPC_SETTINGS = {"horizon": 60, "blocks": [5, 5, 10, 20, 20], "r": 300.0, "u_max": 8.0}
"""Chosen on tuning targets (seeds 1000–1002, disjoint from the studies') of the 1- and
2-segment robots; see the module docstring of rodocp.control.linear_mpc."""
OFFSET_FREE_GAIN = 0.03
"""Gain β of the offset-free Koopman MPC's integral action (``LinearMPC(integral=β)``). Tried:
0.01, 0.03, 0.1 on 1 segment (5 targets of true robot 0: 4.7, 0.42, 2.4 mm median final RMS)
and 0.03, 0.06 on 2 segments (4 targets: 1.3, 0.96 mm); those targets are among the
control-quality study's, so its figures are tuned in-sample (the docs say so)."""
OBSERVER_GAIN = 0.02
"""Gain of the input-disturbance observer (``LinearMPC(offset_free=β)``)."""
NMPC_SETTINGS = {"dt": 0.02, "horizon": 25, "blocks": "auto", "du_max": 1.0, "r": 30.0,
                 "q": "weighted", "max_iter": 10}
"""NonlinearMPC's defaults, written out so the results record them: 0.5 s horizon of 0.02 s
steps in blocks 1, 1, 1, 1, 1, 5, 5, 5, 5, ``|Δu| ≤ 1`` N per step, r = 30."""
RTI_SETTINGS = {k: v for k, v in NMPC_SETTINGS.items() if k != "max_iter"}
"""The real-time iteration's settings: the NMPC's problem, one QP per re-plan (OSQP)."""
RTI_SHORT_SETTINGS = dict(RTI_SETTINGS, horizon=15, nodes_per_segment=3, solver="qpoases")
"""A smaller real-time iteration: a 3-node model, 15 prediction steps (0.3 s) and its QP by
qpOASES (the fastest setting of ``benchmarks/nmpc.py``'s sweep)."""
RTI_MULTI_SETTINGS = dict(RTI_SETTINGS, refresh=3)
"""The multi-level real-time iteration (issue #29): the RTI's problem with the sensitivities
refreshed every 3 re-plans: the NMPC that ``rodocp demo`` and ``rodocp control --controller
nmpc`` run."""


STRAIN_RTI_SETTINGS = dict(RTI_SETTINGS, strain_disturbance_gain=0.05, solver="osqp")
""":class:`rodocp.learned.controller.StrainRTI`: the RTI's problem on the learned model, its state
measured, with an offset-free estimate of the strain dynamics' disturbance. Its QP by OSQP, as
in the committed learned-control results (StrainRTI's default, DAQP, solves the same QP
exactly, 2e-5 N from OSQP's solutions, in a twentieth of the time: ``benchmarks/learned_rti.py``
times both and gives their closed loops' errors)."""


@dataclass(frozen=True)
class ControllerSpec:
    """A comparison's controller: whether it is data-driven, what it is, and whether it is an
    oracle (knows the true robot); ``model`` is the kind of model a data-driven one is built
    from: ``"koopman"`` or a kind of :data:`~rodocp.compare.data.STRAIN_KINDS`."""

    data_driven: bool
    description: str
    oracle: bool = False
    model: str = "koopman"


KOOPMAN = "Koopman MPC"
OFFSET_FREE = "offset-free Koopman MPC"
OBSERVER = "Koopman MPC, input-disturbance observer"
NMPC = "NMPC (IPOPT), 5 nodes/segment"
RTI = "NMPC, RTI, 5 nodes/segment"
RTI_SHORT = "NMPC, RTI, 3 nodes/segment, 0.3 s horizon, qpOASES"
RTI_MULTI = "NMPC, RTI, 5 nodes/segment, refresh 3"
RTI_VARIANTS = {RTI: dict(RTI_SETTINGS, nodes_per_segment=5), RTI_SHORT: RTI_SHORT_SETTINGS,
                RTI_MULTI: dict(RTI_MULTI_SETTINGS, nodes_per_segment=5)}
"""``RealTimeNMPC``'s arguments (besides the robot) of every real-time iteration named here."""
STRAIN_RTI = "learned strain model, RTI"
STRAIN_DAGGER = "learned strain model, closed-loop data, RTI"
QUASI_STATIC = "quasi-static"
OPEN_LOOP = "open loop"
ORACLE = "oracle: true target tensions"
CONTROLLERS = {
    KOOPMAN: ControllerSpec(True, "projected Δu Koopman model (2 delays, least squares), "
                                  "weighted Q, LinearMPC(MPC_SETTINGS)"),
    OFFSET_FREE: ControllerSpec(True, f"the Koopman MPC with integral action on the measured "
                                      f"shape error (integral={OFFSET_FREE_GAIN})"),
    OBSERVER: ControllerSpec(True, f"the Koopman MPC with an input-disturbance observer "
                                   f"(offset_free={OBSERVER_GAIN})"),
    STRAIN_RTI: ControllerSpec(True, "StrainRTI(the true robot's StrainModel("
                                     "STRAIN_MODEL_SETTINGS), STRAIN_RTI_SETTINGS): the RTI on "
                                     "learned curvature dynamics with exact kinematics, its "
                                     "state measured", model="strain"),
    STRAIN_DAGGER: ControllerSpec(True, "StrainRTI(STRAIN_RTI_SETTINGS) on the strain model "
                                        "refined on its own closed loops on the true robot "
                                        "(refine_by_closed_loop, RECOLLECTION_SETTINGS)",
                                  model="strain-dagger"),
    NMPC: ControllerSpec(False, "NonlinearMPC(nominal robot, 5 nodes/segment, NMPC_SETTINGS)"),
    RTI: ControllerSpec(False, "RealTimeNMPC(nominal robot, 5 nodes/segment, RTI_SETTINGS)"),
    RTI_SHORT: ControllerSpec(False, "RealTimeNMPC(nominal robot, RTI_SHORT_SETTINGS)"),
    RTI_MULTI: ControllerSpec(False, "RealTimeNMPC(nominal robot, 5 nodes/segment, "
                                     "RTI_MULTI_SETTINGS): sensitivities every 3 re-plans"),
    QUASI_STATIC: ControllerSpec(False, "QuasiStaticController(nominal robot): inverse "
                                        "statics by IPOPT every step, feed-forward (it "
                                        "never reads the measurement)"),
    OPEN_LOOP: ControllerSpec(False, "holds the nominal robot's inverse statics of the "
                                     "target from the first step"),
    ORACLE: ControllerSpec(False, "holds the true robot's own target tensions (an oracle: "
                                  "no real controller knows them)", oracle=True),
}
"""The controllers of a comparison, by name."""

ALIASES = {"koopman": KOOPMAN, "offset-free": OFFSET_FREE, "observer": OBSERVER,
           "strain-rti": STRAIN_RTI, "strain-dagger": STRAIN_DAGGER,
           "nmpc": RTI_MULTI, "nmpc-ipopt": NMPC, "rti": RTI, "rti-short": RTI_SHORT,
           "quasi-static": QUASI_STATIC, "open-loop": OPEN_LOOP, "oracle": ORACLE}
"""Command-line names of the controllers: ``nmpc`` is the refresh-3 real-time iteration, the
NMPC users meet first; ``nmpc-ipopt`` solves the same problem by IPOPT."""
DEFAULT_CONTROLLERS = ("koopman", "offset-free", "nmpc", "open-loop", "oracle")
"""What ``rodocp compare`` runs unless told otherwise: the data-driven controllers, the NMPC
and the two feed-forward baselines (the quasi-static controller and IPOPT cost one IPOPT solve
per step: ask for them with ``--controllers``)."""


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
        long = ALIASES.get(name, name)
        if long not in CONTROLLERS:
            raise ValueError(f"unknown controller {name!r}; known: {', '.join(ALIASES)}")
        if long in out:
            raise ValueError(f"controller {name!r} is listed twice")
        out.append(long)
    if not out:
        raise ValueError("no controller given")
    return out


def short_name(name: str) -> str:
    """The command-line name of a controller (its long name when it has none)."""
    return {v: k for k, v in ALIASES.items()}.get(name, name)


def make_controller(name: str, nominal: Robot, plant: Robot, target, model=None):
    """A controller for one run (see :data:`CONTROLLERS` for what each is built from).

    Parameters
    ----------
    name
        A long name of :data:`CONTROLLERS`.
    nominal, plant
        The nominal robot (what the model-based controllers know) and the true robot.
    target
        The run's target (the open loop is made for it).
    model
        The true robot's model (:func:`rodocp.compare.data.ensure_true_model`) of the kind
        the data-driven controller names.
    """
    from rodocp.control import LinearMPC, QuasiStaticController, RealTimeNMPC, TargetTensions
    from rodocp.control.nmpc import NonlinearMPC
    from rodocp.control.quasi_static import inverse_statics

    if name in (KOOPMAN, OFFSET_FREE, OBSERVER):
        if model is None:
            raise ValueError(f"{name!r} needs the true robot's Koopman model")
        extra = ({"integral": OFFSET_FREE_GAIN} if name == OFFSET_FREE
                 else {"offset_free": OBSERVER_GAIN} if name == OBSERVER else {})
        return LinearMPC(model, q="weighted", **MPC_SETTINGS, **extra)
    if name in (STRAIN_RTI, STRAIN_DAGGER):
        from rodocp.learned import StrainRTI

        if model is None:
            raise ValueError(f"{name!r} needs the true robot's strain model")
        return StrainRTI(model, **STRAIN_RTI_SETTINGS)
    if name == NMPC:
        return NonlinearMPC(nominal, nodes_per_segment=5, **NMPC_SETTINGS)
    if name in RTI_VARIANTS:
        return RealTimeNMPC(nominal, **RTI_VARIANTS[name])
    if name == QUASI_STATIC:
        return QuasiStaticController(nominal)
    if name == OPEN_LOOP:
        u, _ = inverse_statics(nominal, target.points)
        return TargetTensions(nominal.num_tendons, u)
    if name == ORACLE:
        return TargetTensions(plant.num_tendons)
    raise ValueError(f"unknown controller {name!r}; known: {list(CONTROLLERS)}")


def settings_record(trajectories: int) -> dict:
    """The comparison's settings, as recorded in every results file."""
    from rodocp.compare.settings import DATA_STEPS
    from rodocp.compare.world import DT, POINTS_PER_SEGMENT, TRUE_ROBOTS

    return {"true_robots": TRUE_ROBOTS, "points_per_segment": POINTS_PER_SEGMENT, "dt": DT,
            "data": {"trajectories": trajectories, "steps": DATA_STEPS},
            "koopman_mpc": MPC_SETTINGS,
            "integral_gain": OFFSET_FREE_GAIN, "observer_gain": OBSERVER_GAIN,
            "nmpc": NMPC_SETTINGS, "rti": RTI_SETTINGS,
            "strain_model": STRAIN_MODEL_SETTINGS, "strain_rti": STRAIN_RTI_SETTINGS,
            "recollection": RECOLLECTION_SETTINGS,
            "rti_short": RTI_SHORT_SETTINGS,
            "controllers": {n: {"data_driven": s.data_driven, "oracle": s.oracle,
                                "description": s.description}
                            for n, s in CONTROLLERS.items()}}
