"""Scenarios: how the simulated world differs from what the controllers know (issue #28).

In the ``ideal`` scenario the plant is the model every controller was built from and the
sensors are perfect, so errors fall to the solver's tolerance. On hardware neither holds:

* **measurement noise**: Gaussian σ on every measured coordinate (0.5 mm, as from a motion-capture
  or EM tracker), and on the base frame of every segment after the first the orientation error of
  three markers 50 mm apart (σ / 50 mm rad about each axis). The first segment's base frame is
  the robot's mount, calibrated once: it is not measured and carries no noise. (With noise on
  it, a projected model's points 0.5 m from the base moved by 5 mm RMS for every 0.01 rad, ten
  times the sensor's σ.)
* **model mismatch**: the plant is a *true robot*, the nominal one with seeded parameter errors
  (at scale 1: Young's modulus ±10 %, tendon offsets ±1 mm, bending damping ×[0.5, 2], segment
  lengths ±1 %, uniform draws), optionally with an unmodelled tip payload under gravity
  (a force m·g along −z at the tip).

True robots differ from the nominal one only in their parameters, so they reuse its compiled
code (:mod:`rodocp.rod.parameters`). The controllers are built from the nominal robot; data
for a Koopman model come from the true robot with the same noise, as they would on hardware.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from rodocp.control.targets import Measurement
from rodocp.random_streams import DISJOINT, Stream, check_layout, generator
from rodocp.robot import Robot
from rodocp.shape import Shape

__all__ = ["Scenario", "SCENARIOS", "scenario", "NoisySensor", "MARKER_SPAN"]

MARKER_SPAN = 0.05
"""Distance between the markers that give a segment's base orientation, m."""
STANDARD_GRAVITY = 9.81


@dataclass(frozen=True)
class Scenario:
    """How the simulated world differs from the controllers' nominal robot.

    Parameters
    ----------
    name
        Recorded with every result.
    noise_mm
        σ of the measurement noise on every measured coordinate, mm (0: perfect sensors).
    mismatch
        Scale of the true robot's parameter errors (0: the nominal robot; 1: the magnitudes
        in the module docstring).
    payload_g
        Unmodelled tip payload, g.
    seed
        Seeds the true robot's parameter errors (``true_robot``) and the sensor noise.
    random_streams
        The layout of the random streams (:mod:`rodocp.random_streams`): ``"disjoint"``;
        ``"overlapping"`` only reproduces results made before issue #35.
    """

    name: str = "ideal"
    noise_mm: float = 0.0
    mismatch: float = 0.0
    payload_g: float = 0.0
    seed: int = 0
    random_streams: str = DISJOINT

    def __post_init__(self) -> None:
        check_layout(self.random_streams)
        for key in ("noise_mm", "mismatch", "payload_g"):
            value = getattr(self, key)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"scenario {self.name!r}: {key} must be a finite number >= 0, "
                                 f"got {value!r}")

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed (another true robot and noise draw)."""
        return replace(self, seed=int(seed))

    def describe(self) -> dict:
        """JSON-able record of the scenario."""
        return asdict(self)

    def true_robot(self, nominal: Robot) -> Robot:
        """The plant: ``nominal`` with this scenario's seeded parameter errors and payload."""
        if self.mismatch == 0 and self.payload_g == 0:
            return nominal
        rng = generator(Stream.TRUE_ROBOTS, self.seed, layout=self.random_streams)
        s = self.mismatch
        segments = []
        for seg in nominal.segments:
            mat = seg.material
            material = replace(
                mat, youngs_modulus=mat.youngs_modulus * (1.0 + 0.1 * s * rng.uniform(-1, 1)),
                bending_damping=mat.bending_damping * 2.0 ** (s * rng.uniform(-1, 1)))
            tendons = tuple(_perturbed_tendon(t, 1e-3 * s * rng.uniform(-1, 1))
                            for t in seg.tendons)
            segments.append(replace(seg, material=material, tendons=tendons,
                                    length=seg.length * (1.0 + 0.01 * s * rng.uniform(-1, 1))))
        force = np.asarray(nominal.tip_force) + [0.0, 0.0,
                                                 -1e-3 * self.payload_g * STANDARD_GRAVITY]
        # with a payload only, every seed gives the same robot: its name says so
        name = (f"{nominal.name}_true{self.seed}" if s > 0
                else f"{nominal.name}_payload{self.payload_g:g}g")
        return replace(nominal, segments=tuple(segments), tip_force=tuple(force.tolist()),
                       name=name)

    def sensor(self, points_per_segment: int, run: int | None = None) -> NoisySensor:
        """The measurement of this scenario, seeded by the scenario's seed and, when given,
        ``run`` (e.g. a target's seed: every run of a study then gets its own noise draw)."""
        keys = () if run is None else (run,)
        return NoisySensor(points_per_segment, 1e-3 * self.noise_mm,
                           generator(Stream.RUN_NOISE, self.seed, *keys,
                                     layout=self.random_streams))


def _perturbed_tendon(tendon, error: float):
    """``tendon`` with its distance from the backbone off by ``error`` m: the offset of a
    named routing; a custom routing's distance scaled by (offset + error) / offset, so that a
    custom-routed tendon gets the same geometry error (its offset alone is not its path)."""
    offset = max(1e-4, tendon.offset + error)
    if not callable(tendon.routing):
        return replace(tendon, offset=offset)
    return replace(tendon, offset=offset,
                   routing=ScaledRouting(tendon.routing, offset / tendon.offset))


class ScaledRouting:
    """A custom tendon routing whose distance from the backbone is scaled (a true robot's
    geometry error): ``r(s) = (f·x(s), f·y(s), z(s))`` of the routing ``x, y, z``."""

    def __init__(self, routing, factor: float):
        self.routing, self.factor = routing, float(factor)

    def __call__(self, s):
        import casadi as ca

        r = ca.reshape(ca.SX(self.routing(s)), 3, 1) if isinstance(s, ca.SX) else \
            ca.reshape(self.routing(s), 3, 1)
        return ca.vertcat(self.factor * r[0], self.factor * r[1], r[2])


class NoisySensor:
    """Motion capture with Gaussian noise of σ (m) on every coordinate (see module docstring)."""

    def __init__(self, points_per_segment: int, sigma: float, rng: np.random.Generator):
        self.points_per_segment, self.sigma, self.rng = int(points_per_segment), float(sigma), rng

    def measure(self, shape: Shape) -> Measurement:
        """The measurement of ``shape``: exact when σ = 0."""
        return self.perturb(Measurement.from_shape(shape, self.points_per_segment))

    def perturb(self, exact: Measurement) -> Measurement:
        """The noisy reading of an exact measurement (``exact`` itself when σ = 0)."""
        if self.sigma == 0:
            return exact
        noise = self.rng.normal(0.0, self.sigma, exact.points.shape)
        base_noise = self.rng.normal(0.0, self.sigma, exact.base_positions.shape)
        angles = self.rng.normal(0.0, self.sigma / MARKER_SPAN, exact.base_positions.shape)
        base_noise[0] = angles[0] = 0.0  # the mount: known, not measured
        rotations = Rotation.from_rotvec(angles).as_matrix() @ exact.base_rotations
        return Measurement(exact.points + noise, exact.base_positions + base_noise, rotations)


SCENARIOS = {
    "ideal": Scenario("ideal"),
    "noisy": Scenario("noisy", noise_mm=0.5),
    "mismatch": Scenario("mismatch", mismatch=1.0),
    "realistic": Scenario("realistic", noise_mm=0.5, mismatch=1.0),
}
"""The named scenarios (``--scenario``)."""


def scenario(name: str, seed: int = 0, random_streams: str = DISJOINT) -> Scenario:
    """A named scenario (:data:`SCENARIOS`) with ``seed`` (and the random streams' layout).

    Raises
    ------
    ValueError
        For an unknown name or layout.
    """
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; allowed: {', '.join(SCENARIOS)}")
    return replace(SCENARIOS[name].with_seed(seed), random_streams=check_layout(random_streams))
