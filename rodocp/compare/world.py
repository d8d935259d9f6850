"""The world of a comparison: a named scenario and its seeded true robots.

A comparison runs in a named scenario (``ideal``, ``noisy``, ``mismatch``, ``realistic``,
:mod:`rodocp.control.scenario`) with :data:`TRUE_ROBOTS` seeded true robots per nominal robot:
target seed ``s`` is run on true robot ``s mod TRUE_ROBOTS``, so that a result is not one lucky
draw. A world without parameter errors or payload (``ideal``, ``noisy``) has one robot, the
nominal one, and one data set and model of it (world seed 0). Targets are the true robot's own
static shapes at tensions U(0, 8) N seeded by the target seed
(:func:`rodocp.control.random_target`).
"""

from __future__ import annotations

from dataclasses import replace

from rodocp.control.scenario import Scenario, scenario
from rodocp.random_streams import DISJOINT

__all__ = ["has_true_robots", "TRUE_ROBOTS", "POINTS_PER_SEGMENT", "DT", "world", "world_key",
           "floor_rms_mm", "floor_mse", "FLOOR_RMS_MM_IDEAL"]

TRUE_ROBOTS = 3
"""True robots per nominal robot (seeds 0, 1, 2 of the scenario)."""
POINTS_PER_SEGMENT = 10
"""Measured points per segment (the controllers' and the Koopman models' shape)."""
DT = 0.01
"""Simulation step of the plant, s."""
FLOOR_RMS_MM_IDEAL = 1e-3
"""Below 1 µm RMS an ideal-scenario error says only that the loop met the solver's tolerance:
tables write "≤ floor" there."""


def world(scenario_name: str, target_seed: int, *, random_streams: str = DISJOINT,
          mismatch: float | None = None, payload_g: float | None = None) -> Scenario:
    """The scenario of target ``target_seed``.

    Parameters
    ----------
    scenario_name
        A name of :data:`rodocp.control.scenario.SCENARIOS`.
    target_seed
        The target's seed; its true robot is number ``target_seed mod TRUE_ROBOTS``.
    random_streams
        The random-stream layout (:mod:`rodocp.random_streams`).
    mismatch, payload_g
        Override the named scenario's parameter-error scale and tip payload (the mismatch
        sweep).
    """
    w = scenario(scenario_name, int(target_seed) % TRUE_ROBOTS, random_streams)
    if mismatch is not None:
        w = replace(w, mismatch=float(mismatch))
    if payload_g is not None:
        w = replace(w, payload_g=float(payload_g))
    if not has_true_robots(w):  # one robot, the nominal one: one data set, one model
        w = replace(w, seed=0)
    return w


def has_true_robots(w: Scenario) -> bool:
    """Whether the world's plant differs from the nominal robot (parameter errors or a
    payload): then each of its :data:`TRUE_ROBOTS` seeds is a robot of its own; else every
    target runs on the nominal robot, world seed 0."""
    return w.mismatch > 0 or w.payload_g > 0


def world_key(w: Scenario) -> str:
    """Folder name of a world's data and models: what the plant and the sensor are.

    The scenario's name does not matter: ``ideal`` and ``noisy`` share a plant, and a world
    without parameter errors has one true robot, the nominal one.
    """
    if w.mismatch > 0:
        robot = f"true{w.seed}_m{w.mismatch:g}_p{w.payload_g:g}g"
    else:  # every seed gives the same plant
        robot = f"nominal_p{w.payload_g:g}g" if w.payload_g > 0 else "nominal"
    return f"{robot}_noise{w.noise_mm:g}mm"


def floor_rms_mm(noise_mm: float) -> float:
    """The smallest RMS shape error a table shows, mm: the sensor noise σ, or
    :data:`FLOOR_RMS_MM_IDEAL` without noise."""
    return max(float(noise_mm), FLOOR_RMS_MM_IDEAL)


def floor_mse(noise_mm: float) -> float:
    """Floor of the shape MSE, m² (:func:`floor_rms_mm` squared)."""
    return (1e-3 * floor_rms_mm(noise_mm)) ** 2
