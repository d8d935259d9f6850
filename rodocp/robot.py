"""Robot definitions: materials, segments, tendons; TOML loading and validation.

A :class:`Robot` is a validated, immutable description of a tendon-driven continuum robot. It is
the only input the symbolic rod model needs. Robots are loaded from TOML files (schema in
``design.md``) or built directly in Python, where a tendon routing may also be any CasADi
expression of arclength.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

__all__ = [
    "Material",
    "Tendon",
    "Segment",
    "Robot",
    "robot_to_toml",
    "RobotDefinitionError",
    "DYNAMICS",
    "load_robot",
    "available_models",
]


class RobotDefinitionError(ValueError):
    """A robot definition (TOML file or Python arguments) is invalid."""


RoutingFunction = Callable[[ca.SX], ca.SX]
ROUTINGS = ("straight", "helical")
SPANS = ("segment", "base")
DYNAMICS = {
    "full": "translational and rotary inertia (Till, Aloi & Rucker 2019)",
    "paper": "the paper's model: no translational inertia (the linear-momentum balance is "
             "static at every instant), rotary inertia and Kelvin–Voigt damping kept",
}
"""The two rod dynamics, by the name every command's ``--dynamics`` option takes."""


def _fail(where: str, key: str, value: Any, allowed: str) -> None:
    raise RobotDefinitionError(f"{where}: invalid {key} = {value!r}; {allowed}")


def _check_positive(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        _fail(where, key, value, "expected a finite number")
    if value <= 0:
        _fail(where, key, value, "expected a number > 0")
    return float(value)


def _check_vector3(where: str, key: str, value: Any) -> tuple[float, float, float]:
    ok = isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 3
    if ok:
        ok = all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
    if not ok:
        _fail(where, key, value, "expected a list of 3 finite numbers")
    return (float(value[0]), float(value[1]), float(value[2]))


@dataclass(frozen=True)
class Material:
    """Backbone material and cross-section (solid circular rod)."""

    youngs_modulus: float = 200e9
    """Young's modulus E in Pa."""
    poisson_ratio: float = 0.3
    """Poisson ratio ν; the shear modulus is G = E / (2 (1 + ν))."""
    density: float = 8000.0
    """Density ρ in kg/m³."""
    radius: float = 0.001
    """Backbone radius in m."""
    bending_damping: float = 5e-4
    """Kelvin–Voigt bending and torsion damping in N·m²·s."""

    def __post_init__(self) -> None:
        where = "material"
        for name in ("youngs_modulus", "density", "radius"):
            _check_positive(where, name, getattr(self, name))
        nu = self.poisson_ratio
        if isinstance(nu, bool) or not isinstance(nu, int | float) or not -1.0 < nu < 0.5:
            _fail(where, "poisson_ratio", nu, "expected a number in (-1, 0.5)")
        b = self.bending_damping
        if isinstance(b, bool) or not isinstance(b, int | float) or not (b >= 0 and b < math.inf):
            _fail(where, "bending_damping", b, "expected a finite number >= 0")

    @property
    def shear_modulus(self) -> float:
        """Shear modulus G in Pa."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def area(self) -> float:
        """Cross-section area A in m²."""
        return math.pi * self.radius**2

    @property
    def second_moment(self) -> float:
        """Second moment of area I = π r⁴ / 4 in m⁴."""
        return math.pi * self.radius**4 / 4.0

    @property
    def bending_stiffness(self) -> float:
        """Bending stiffness E·I in N·m²."""
        return self.youngs_modulus * self.second_moment

    @property
    def stiffness_matrix(self) -> np.ndarray:
        """Bending/torsion stiffness K_bt = diag(EI, EI, 2GI)."""
        i = self.second_moment
        return np.diag([self.youngs_modulus * i, self.youngs_modulus * i,
                        2.0 * self.shear_modulus * i])

    @property
    def damping_matrix(self) -> np.ndarray:
        """Kelvin–Voigt damping B_bt = b·I₃."""
        return self.bending_damping * np.eye(3)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """Second moments of area J = diag(I, I, 2I) in m⁴."""
        i = self.second_moment
        return np.diag([i, i, 2.0 * i])


def expression_fingerprint(expression: ca.SX, *symbols: ca.SX) -> str:
    """A SHA-256 prefix of ``expression``'s algorithm in ``symbols`` with every constant at full
    precision (``str(SX)`` prints about 6 significant digits: ``0.0012345678901234*cos(s)`` and
    ``0.0012345678901299*cos(s)`` print the same)."""
    f = ca.Function("expression", list(symbols), [expression])
    ops = []
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        constant = float(f.instruction_constant(k)).hex() if op == ca.OP_CONST else ""
        ops.append(f"{op} {f.instruction_output(k)} {f.instruction_input(k)} {constant}")
    return hashlib.sha256("\n".join(ops).encode()).hexdigest()[:20]


@dataclass(frozen=True)
class Tendon:
    """One tendon: where it runs in the body frame and which part of the robot it spans."""

    offset: float
    """Distance from the centreline in m."""
    angle: float = 0.0
    """Angle about the backbone in degrees; 0° sits at body-frame +x."""
    routing: str | RoutingFunction = "straight"
    """``"straight"``, ``"helical"``, or a function s ↦ r(s) (CasADi SX, body frame, m)."""
    turns_per_meter: float = 0.0
    """Helical routing only: turns of the tendon about the backbone per metre of arclength."""
    span: str = "segment"
    """``"segment"``: from its segment's base disk to its tip disk; ``"base"``: from the robot
    base to its segment's tip disk."""

    def __post_init__(self) -> None:
        where = "tendon"
        _check_positive(where, "offset", self.offset)
        if not isinstance(self.angle, int | float) or not math.isfinite(self.angle):
            _fail(where, "angle", self.angle, "expected a finite number of degrees")
        if not callable(self.routing) and self.routing not in ROUTINGS:
            _fail(where, "routing", self.routing,
                  f"allowed: {', '.join(ROUTINGS)} (or, in Python, a CasADi function of s)")
        if self.span not in SPANS:
            _fail(where, "span", self.span, f"allowed: {', '.join(SPANS)}")
        tpm = self.turns_per_meter
        if isinstance(tpm, bool) or not isinstance(tpm, int | float) or not math.isfinite(tpm):
            _fail(where, "turns_per_meter", tpm, "expected a finite number")
        if self.routing == "straight" and tpm != 0.0:
            _fail(where, "turns_per_meter", tpm, "only allowed with routing = \"helical\"")
        if callable(self.routing):
            r = ca.SX(self.routing(ca.SX.sym("s")))
            if r.numel() != 3:
                _fail(where, "routing", self.routing,
                      f"a routing function must return a 3-vector, got shape {r.shape}")

    def position(self, s: ca.SX) -> ca.SX:
        """Body-frame tendon position r(s) at arclength ``s`` from the tendon's start."""
        if callable(self.routing):
            return ca.reshape(ca.SX(self.routing(s)), 3, 1)
        theta = math.radians(self.angle)
        if self.routing == "helical":
            theta = theta + 2.0 * math.pi * self.turns_per_meter * s
        return self.offset * ca.vertcat(ca.cos(theta), ca.sin(theta), 0)

    def describe(self) -> dict[str, Any]:
        """JSON-able description; a custom routing is recorded by its expression, as CasADi
        prints it (about 6 digits) and with the exact fingerprint of its algorithm
        (``expression_fingerprint``), so that two routings differing in any digit differ."""
        d: dict[str, Any] = {"offset": self.offset, "angle": self.angle, "span": self.span}
        if callable(self.routing):
            s = ca.SX.sym("s")
            r = self.position(s)
            d["routing"] = f"expression: {r} (exact: {expression_fingerprint(r, s)})"
        else:
            d["routing"] = self.routing
            if self.routing == "helical":
                d["turns_per_meter"] = self.turns_per_meter
        return d


@dataclass(frozen=True)
class Segment:
    """One segment of the backbone with the tendons that terminate at its tip disk."""

    length: float
    """Arclength of the segment in m."""
    nodes: int = 100
    """Number of spatial steps."""
    tendons: tuple[Tendon, ...] = ()
    """Tendons ending at this segment's tip, in the order of the tension vector."""
    material: Material = field(default_factory=Material)
    """Backbone material of this segment."""

    def __post_init__(self) -> None:
        where = "segment"
        _check_positive(where, "length", self.length)
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or self.nodes < 1:
            _fail(where, "nodes", self.nodes, "expected an integer >= 1")
        object.__setattr__(self, "tendons", tuple(self.tendons))
        for t in self.tendons:
            if not isinstance(t, Tendon):
                _fail(where, "tendons", t, "expected rodocp.Tendon objects")
        if not isinstance(self.material, Material):
            _fail(where, "material", self.material, "expected a rodocp.Material")


@dataclass(frozen=True)
class Robot:
    """A tendon-driven continuum robot: segments from base to tip, loads and options."""

    segments: tuple[Segment, ...]
    """Segments from the base (clamped at the origin, backbone along +z) to the free tip."""
    name: str = "robot"
    """Name used in file names and logs."""
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Gravitational acceleration in m/s² (world frame)."""
    tip_force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """External force at the free end in N (world frame)."""
    tip_moment: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """External moment at the free end in N·m (world frame)."""
    alpha: float = -0.2
    """BDF-α parameter of the time discretization (−0.5 ≤ α ≤ 0)."""
    air_drag: float = 0.0
    """Linear air-drag coefficient in N·s/m² (force per length per velocity)."""
    translational_inertia: bool = True
    """Full physics (True): the linear-momentum balance carries ρA(q_t + ω×q) and the air
    drag, as in Till et al. 2019. The paper's model (False): it is static at every instant;
    rotary inertia and damping stay, statics is unchanged (see :data:`DYNAMICS`)."""
    shear_coupling: bool = True
    """Keep the shear coupling e3 × n in the dynamic moment balance (True, consistent with the
    statics, which needs it). False drops it, as the paper's printed equation does: an option
    for measuring what that omission changes; statics always keeps the term."""

    def __post_init__(self) -> None:
        where = f"robot {self.name!r}"
        object.__setattr__(self, "segments", tuple(self.segments))
        if not self.segments:
            _fail(where, "segments", [], "a robot needs at least one segment")
        for s in self.segments:
            if not isinstance(s, Segment):
                _fail(where, "segments", s, "expected rodocp.Segment objects")
        for key in ("gravity", "tip_force", "tip_moment"):
            object.__setattr__(self, key, _check_vector3(where, key, getattr(self, key)))
        if not isinstance(self.alpha, int | float) or not -0.5 <= self.alpha <= 0.0:
            _fail(where, "alpha", self.alpha, "expected a number in [-0.5, 0]")
        if not isinstance(self.air_drag, int | float) or not 0.0 <= self.air_drag < math.inf:
            _fail(where, "air_drag", self.air_drag, "expected a finite number >= 0")
        if not isinstance(self.translational_inertia, bool):
            _fail(where, "translational_inertia", self.translational_inertia,
                  "expected true (full physics) or false (the paper's dynamics)")
        if not isinstance(self.shear_coupling, bool):
            _fail(where, "shear_coupling", self.shear_coupling,
                  "expected true (keep e3 × n, default) or false (drop it from the dynamics)")

    @property
    def dynamics(self) -> str:
        """``"full"`` or ``"paper"``: which rod dynamics this robot uses (:data:`DYNAMICS`)."""
        return "full" if self.translational_inertia else "paper"

    @staticmethod
    def dynamics_of(description: Mapping[str, Any]) -> str:
        """``"full"`` or ``"paper"`` of a stored :meth:`describe` (older ones: full)."""
        inertia = description.get("dynamics", {}).get("translational_inertia", True)
        return "full" if inertia else "paper"

    def with_dynamics(self, dynamics: str) -> Robot:
        """A copy with the named rod dynamics, ``"full"`` or ``"paper"`` (:data:`DYNAMICS`).

        Raises
        ------
        ValueError
            For any other name.
        """
        if dynamics not in DYNAMICS:
            raise ValueError(f"unknown dynamics {dynamics!r}; allowed: {', '.join(DYNAMICS)}")
        return replace(self, translational_inertia=dynamics == "full")

    def for_statics(self) -> Robot:
        """This robot with the dynamics options at their defaults: statics does not depend on
        them, so one compiled statics solver serves every variant."""
        return replace(self, translational_inertia=True, shear_coupling=True)

    @property
    def num_segments(self) -> int:
        """Number of segments."""
        return len(self.segments)

    @property
    def num_tendons(self) -> int:
        """Total number of tendons = length of the tension vector."""
        return sum(len(s.tendons) for s in self.segments)

    @property
    def length(self) -> float:
        """Total backbone length in m."""
        return float(sum(s.length for s in self.segments))

    @property
    def num_nodes(self) -> int:
        """Number of backbone nodes of a :class:`~rodocp.Shape` (Σ nodes + 1)."""
        return sum(s.nodes for s in self.segments) + 1

    @property
    def segment_starts(self) -> np.ndarray:
        """Arclength at the base of every segment, shape (num_segments,)."""
        return np.concatenate([[0.0], np.cumsum([s.length for s in self.segments])[:-1]])

    @property
    def segment_node_index(self) -> np.ndarray:
        """Index of every segment's base node in a Shape, plus the tip node, (num_segments+1,)."""
        return np.concatenate([[0], np.cumsum([s.nodes for s in self.segments])])

    def tension_slices(self) -> list[slice]:
        """Slice of the tension vector belonging to each segment."""
        out, k = [], 0
        for s in self.segments:
            out.append(slice(k, k + len(s.tendons)))
            k += len(s.tendons)
        return out

    def check_tensions(self, tensions: Any) -> np.ndarray:
        """Validate a tension vector and return it as a float array (N).

        Raises
        ------
        ValueError
            If the length is not :attr:`num_tendons`, or a value is negative or not finite.
        """
        t = np.atleast_1d(np.asarray(tensions, dtype=float)).ravel()
        if t.size != self.num_tendons:
            raise ValueError(
                f"robot {self.name!r} has {self.num_tendons} tendons, got {t.size} tensions")
        if not np.all(np.isfinite(t)):
            raise ValueError(f"tensions must be finite, got {t.tolist()}")
        if np.any(t < 0):
            raise ValueError(
                f"tendons can only pull: tensions must be >= 0 N, got {t.tolist()}")
        return t

    def describe(self) -> dict[str, Any]:
        """A JSON-able description of the whole robot (stored with data and caches)."""
        return {
            "name": self.name,
            "gravity": list(self.gravity),
            "tip_load": {"force": list(self.tip_force), "moment": list(self.tip_moment)},
            "options": {"alpha": self.alpha, "air_drag": self.air_drag},
            # shear_coupling only when dropped: the descriptions (and hashes) of every robot
            # that keeps the term are those of the data sets and models made before it existed
            "dynamics": {"translational_inertia": self.translational_inertia,
                         **({} if self.shear_coupling else {"shear_coupling": False})},
            "segments": [
                {
                    "length": s.length,
                    "nodes": s.nodes,
                    "material": {f.name: getattr(s.material, f.name) for f in fields(Material)},
                    "tendons": [t.describe() for t in s.tendons],
                }
                for s in self.segments
            ],
        }

    def spec_hash(self) -> str:
        """SHA-256 of the canonical description (identifies the physics of this robot)."""
        cached = self.__dict__.get("_spec_hash")
        if cached is None:  # a frozen robot's description never changes: computed once
            blob = json.dumps(self.describe(), sort_keys=True).encode()
            cached = hashlib.sha256(blob).hexdigest()
            object.__setattr__(self, "_spec_hash", cached)
        return cached

    def with_changes(self, **changes: Any) -> Robot:
        """A copy with some top-level fields replaced (e.g. ``tip_force``)."""
        return replace(self, **changes)


# ---------------------------------------------------------------------------------------------
# TOML loading
# ---------------------------------------------------------------------------------------------

_TOP_KEYS = ("name", "gravity", "material", "segments", "tip_load", "options", "dynamics")
_MATERIAL_KEYS = tuple(f.name for f in fields(Material))
_SEGMENT_KEYS = ("length", "nodes", "tendons", "material") + _MATERIAL_KEYS
_TENDON_KEYS = ("offset", "angle", "routing", "turns_per_meter", "span")
_TIP_KEYS = ("force", "moment")
_OPTION_KEYS = ("alpha", "air_drag")
_DYNAMICS_KEYS = ("translational_inertia", "shear_coupling")


def _check_keys(where: str, table: Mapping[str, Any], allowed: Sequence[str]) -> None:
    if not isinstance(table, Mapping):
        raise RobotDefinitionError(f"{where}: expected a table, got {table!r}")
    for key in table:
        if key not in allowed:
            near = difflib.get_close_matches(key, allowed, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise RobotDefinitionError(
                f"{where}: unknown key {key!r}; {hint}allowed keys: {', '.join(allowed)}")


def _wrap(where: str, build: Callable[[], Any]) -> Any:
    """Build a dataclass, prefixing validation errors with the file/table location."""
    try:
        return build()
    except RobotDefinitionError as err:
        raise RobotDefinitionError(f"{where}: {err}") from None
    except TypeError as err:
        raise RobotDefinitionError(f"{where}: {err}") from None


def robot_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Robot:
    """Build a :class:`Robot` from a parsed TOML document (see ``design.md`` for the schema)."""
    _check_keys(source, data, _TOP_KEYS)
    material_table = data.get("material", {})
    _check_keys(f"{source} [material]", material_table, _MATERIAL_KEYS)
    base_material = _wrap(f"{source} [material]", lambda: Material(**material_table))
    raw_segments = data.get("segments")
    if not isinstance(raw_segments, list) or not raw_segments:
        raise RobotDefinitionError(
            f"{source}: invalid segments = {raw_segments!r}; expected at least one [[segments]]")
    segments = []
    for i, seg in enumerate(raw_segments):
        where = f"{source} [[segments]] #{i + 1}"
        _check_keys(where, seg, _SEGMENT_KEYS)
        overrides = {k: seg[k] for k in _MATERIAL_KEYS if k in seg}
        if "material" in seg:
            _check_keys(f"{where} material", seg["material"], _MATERIAL_KEYS)
            overrides.update(seg["material"])
        material = _wrap(where, lambda o=overrides: replace(base_material, **o))
        tendons = []
        raw_tendons = seg.get("tendons", [])
        if not isinstance(raw_tendons, list):
            raise RobotDefinitionError(f"{where}: invalid tendons = {raw_tendons!r}; "
                                       "expected [[segments.tendons]] tables")
        for j, ten in enumerate(raw_tendons):
            twhere = f"{where} tendon #{j + 1}"
            _check_keys(twhere, ten, _TENDON_KEYS)
            if "offset" not in ten:
                raise RobotDefinitionError(f"{twhere}: missing key 'offset' (m from centreline)")
            tendons.append(_wrap(twhere, lambda t=ten: Tendon(**t)))
        if "length" not in seg:
            raise RobotDefinitionError(f"{where}: missing key 'length' (m)")
        segments.append(_wrap(where, lambda s=seg, m=material, t=tendons: Segment(
            length=s["length"], nodes=s.get("nodes", 100), tendons=tuple(t), material=m)))
    tip = data.get("tip_load", {})
    _check_keys(f"{source} [tip_load]", tip, _TIP_KEYS)
    options = data.get("options", {})
    _check_keys(f"{source} [options]", options, _OPTION_KEYS)
    dynamics = data.get("dynamics", {})
    _check_keys(f"{source} [dynamics]", dynamics, _DYNAMICS_KEYS)
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise RobotDefinitionError(f"{source}: invalid name = {name!r}; expected a string")
    return _wrap(source, lambda: Robot(
        segments=tuple(segments), name=name,
        gravity=data.get("gravity", (0.0, 0.0, 0.0)),
        tip_force=tip.get("force", (0.0, 0.0, 0.0)),
        tip_moment=tip.get("moment", (0.0, 0.0, 0.0)),
        **options, **dynamics))


def robot_to_toml(robot: Robot) -> str:
    """The TOML definition of ``robot`` (the schema of :func:`load_robot`), every number at
    full precision, so that loading it gives the same robot (the same spec hash).

    Raises
    ------
    ValueError
        For a tendon with a custom (Python) routing, which a TOML file cannot hold.
    """
    def num(x) -> str:
        return repr(float(x))

    def vec(v) -> str:
        return "[" + ", ".join(num(x) for x in v) + "]"

    lines = [f"name = {json.dumps(robot.name)}", f"gravity = {vec(robot.gravity)}", "",
             "[options]", f"alpha = {num(robot.alpha)}", f"air_drag = {num(robot.air_drag)}",
             "", "[dynamics]",
             f"translational_inertia = {str(robot.translational_inertia).lower()}",
             f"shear_coupling = {str(robot.shear_coupling).lower()}", "", "[tip_load]",
             f"force = {vec(robot.tip_force)}", f"moment = {vec(robot.tip_moment)}"]
    for k, seg in enumerate(robot.segments):
        lines += ["", "[[segments]]", f"length = {num(seg.length)}", f"nodes = {seg.nodes}"]
        lines += [f"{f.name} = {num(getattr(seg.material, f.name))}"
                  for f in fields(Material)]
        for j, t in enumerate(seg.tendons):
            if callable(t.routing):
                raise ValueError(f"segment {k}, tendon {j}: a custom routing (a Python "
                                 f"function) cannot be written to TOML")
            lines += ["  [[segments.tendons]]", f"  offset = {num(t.offset)}",
                      f"  angle = {num(t.angle)}", f"  routing = {json.dumps(t.routing)}",
                      f"  span = {json.dumps(t.span)}"]
            if t.routing == "helical":
                lines.append(f"  turns_per_meter = {num(t.turns_per_meter)}")
    return "\n".join(lines) + "\n"


def available_models() -> list[str]:
    """Names of the robot definitions shipped with rodocp."""
    root = resources.files("rodocp.models")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_robot(path_or_name: str | Path, dynamics: str | None = None) -> Robot:
    """Load a robot from a TOML file, or by the name of a shipped model (``"tendon_3seg"``).

    Parameters
    ----------
    path_or_name
        A ``.toml`` file or the name of a shipped model (:func:`available_models`).
    dynamics
        ``"full"`` or ``"paper"`` (:data:`DYNAMICS`) to override the definition's
        ``[dynamics] translational_inertia``; None keeps what the definition says.

    Raises
    ------
    RobotDefinitionError
        If the file does not exist, is not valid TOML, the definition is invalid, or
        ``dynamics`` is not a known name.

    Examples
    --------
    >>> robot = load_robot("tendon_3seg", dynamics="paper")   # doctest: +SKIP
    >>> robot.translational_inertia
    False
    """
    robot = _load_definition(path_or_name)
    if dynamics is None:
        return robot
    if dynamics not in DYNAMICS:
        raise RobotDefinitionError(
            f"unknown dynamics {dynamics!r}; allowed: "
            + "; ".join(f"{k} ({v})" for k, v in DYNAMICS.items()))
    return robot.with_dynamics(dynamics)


def _load_definition(path_or_name: str | Path) -> Robot:
    path = Path(path_or_name)
    if path.suffix != ".toml" and not path.exists():
        candidate = resources.files("rodocp.models") / f"{path_or_name}.toml"
        if not candidate.is_file():
            names = available_models()
            near = difflib.get_close_matches(str(path_or_name), names, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise RobotDefinitionError(
                f"unknown model {str(path_or_name)!r}; {hint}shipped models: {', '.join(names)} "
                "(or give the path of a .toml file)")
        text, source = candidate.read_text(), f"{path_or_name}.toml"
    else:
        if not path.is_file():
            raise RobotDefinitionError(f"robot file not found: {path}")
        text, source = path.read_text(), str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise RobotDefinitionError(f"{source}: malformed TOML: {err}") from None
    return robot_from_dict(data, source)
