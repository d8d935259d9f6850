"""A robot split into its topology and its physical parameters.

The compiled rod functions depend on a robot's **topology** only: the number of segments, the
nodes of each, the tendons of each with their routing kind (straight, helical, or the
expression of a custom routing) and span, and the dynamics options that change the equations
(translational inertia, shear coupling). Every **physical parameter** is a run-time input of
that code, one vector ``params`` (:func:`parameter_vector`):

========================  =====================================================================
block                     entries
========================  =====================================================================
robot (10)                gravity (3, m/s²), tip force (3, N), tip moment (3, N·m), air drag
per segment (6)           length, Young's modulus, Poisson ratio, density, radius, damping
per tendon (3)            offset (m), angle (degrees), helical turns per metre
========================  =====================================================================

so a robot that differs from a compiled one only in these numbers reuses the compiled code
(Young's modulus, a tendon moved by a millimetre, a tip load, a longer segment). The time
integrator's α is not compiled in either (the step's c0 is an input).

Inside the symbolic model each segment sees a shorter vector of derived quantities
(:func:`segment_parameters`): its bending/torsion stiffness, damping, mass and rotary inertia
per length, the gravity and drag, and the geometry of the tendons that run through it, so that
segments of equal topology share one compiled function whatever their materials.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from rodocp.robot import Robot, Tendon

__all__ = ["parameter_names", "parameter_vector", "topology", "topology_label",
           "routing_kind", "segment_parameters",
           "SEGMENT_QUANTITIES", "TENDON_QUANTITIES"]

ROBOT_PARAMETERS = ("gravity_x", "gravity_y", "gravity_z", "tip_force_x", "tip_force_y",
                    "tip_force_z", "tip_moment_x", "tip_moment_y", "tip_moment_z", "air_drag")
SEGMENT_PARAMETERS = ("length", "youngs_modulus", "poisson_ratio", "density", "radius",
                      "bending_damping")
TENDON_PARAMETERS = ("offset", "angle", "turns_per_meter")

SEGMENT_QUANTITIES = ("length", "K_x", "K_y", "K_z", "damping", "rho_A", "rhoJ_x", "rhoJ_y",
                      "rhoJ_z", "gravity_x", "gravity_y", "gravity_z", "air_drag")
"""Entries of a segment's derived vector (:func:`segment_parameters`), before its tendons."""
TENDON_QUANTITIES = ("x0", "y0", "turns_per_meter", "lead")
"""Entries per active tendon of a segment's derived vector: its body-frame position at its
own arclength 0 (offset · (cos, sin) of its angle: computed once per call, not at every stage
point), its helical pitch, and ``lead``, the tendon's own arclength at the segment's base."""


def parameter_names(robot: Robot) -> list[str]:
    """Names of the entries of :func:`parameter_vector`, e.g. ``"segment1.radius"``."""
    names = list(ROBOT_PARAMETERS)
    for k in range(robot.num_segments):
        names += [f"segment{k}.{p}" for p in SEGMENT_PARAMETERS]
    names += [f"tendon{j}.{p}" for j in range(robot.num_tendons) for p in TENDON_PARAMETERS]
    return names


def parameter_vector(robot: Robot) -> np.ndarray:
    """The robot's physical parameters as the compiled functions take them (module docstring)."""
    values = [*robot.gravity, *robot.tip_force, *robot.tip_moment, robot.air_drag]
    for seg in robot.segments:
        mat = seg.material
        values += [seg.length, mat.youngs_modulus, mat.poisson_ratio, mat.density, mat.radius,
                   mat.bending_damping]
    for seg in robot.segments:
        for t in seg.tendons:
            values += [t.offset, t.angle, t.turns_per_meter]
    return np.asarray(values, dtype=float)


def routing_kind(tendon: Tendon) -> str:
    """``"straight"``, ``"helical"``, or a custom routing's expression (the part of a tendon
    that belongs to the topology)."""
    if callable(tendon.routing):  # its numbers are in the expression: part of the topology
        return tendon.describe()["routing"]
    return tendon.routing


def topology(robot: Robot) -> dict[str, Any]:
    """Everything the structure of the compiled code depends on (JSON-able; no parameter)."""
    return {
        "segments": [{"nodes": s.nodes,
                      "tendons": [[routing_kind(t), t.span] for t in s.tendons]}
                     for s in robot.segments],
        "translational_inertia": robot.translational_inertia,
        "shear_coupling": robot.shear_coupling,
    }


def topology_label(kind: str, robot: Robot) -> str:
    """A readable name for compiled code of ``kind`` (the cache folder adds the topology's
    hash), e.g. ``"dynamics_3seg_paper"``: never the robot's own name, which a copy with other
    parameters may change."""
    dynamics = "" if kind == "statics" else f"_{robot.dynamics}"
    return f"{kind}_{robot.num_segments}seg{dynamics}"


def segment_parameters(robot: Robot, k: int, params: Any, tendons: list) -> Any:
    """Segment ``k``'s derived quantities (:data:`SEGMENT_QUANTITIES`, then
    :data:`TENDON_QUANTITIES` for each of ``tendons``, its active tendons) from the robot's
    ``params`` (:func:`parameter_vector`): numeric (DM) for numbers, symbolic for symbols."""
    if isinstance(params, np.ndarray | list | tuple):
        params = ca.DM(np.asarray(params, float))
    n_seg, n_ten = len(SEGMENT_PARAMETERS), len(TENDON_PARAMETERS)
    first_seg = len(ROBOT_PARAMETERS)
    first_tendon = first_seg + n_seg * robot.num_segments
    seg = params[first_seg + n_seg * k:first_seg + n_seg * (k + 1)]
    length, E, nu, rho, radius, damping = (seg[i] for i in range(n_seg))
    inertia = math.pi * radius**4 / 4.0
    area = math.pi * radius**2
    shear = E / (2.0 * (1.0 + nu))
    out = [length, E * inertia, E * inertia, 2.0 * shear * inertia, damping, rho * area,
           rho * inertia, rho * inertia, 2.0 * rho * inertia, params[0], params[1], params[2],
           params[9]]
    # the tendon's own arclength at this segment's base: a tendon from the robot base has
    # crossed every segment before this one; a segment's own tendon runs only in it
    before = sum((params[first_seg + n_seg * j] for j in range(k)), 0.0 * length)
    for t in tendons:
        j = t.index
        geometry = params[first_tendon + n_ten * j:first_tendon + n_ten * (j + 1)]
        lead = before if t.tendon.span == "base" else 0.0 * length
        angle = geometry[1] * (math.pi / 180.0)
        out += [geometry[0] * ca.cos(angle), geometry[0] * ca.sin(angle), geometry[2], lead]
    return ca.vertcat(*out)

