"""The compiled rod functions take the physical parameters at run time (issue #27).

* The parametric functions give the numbers of the code that compiled each robot's parameters
  in: ``tests/data/parameter_reference.json`` holds, for three robots of one topology with every
  parameter drawn, the statics, ten steps of both dynamics and the step Jacobian, computed by
  commit 25d7163 (``python tools/parameter_reference.py WORKTREE OUT.json``).
* A robot that differs from a compiled one only in its parameters compiles nothing, and its
  shape changes as the physics says.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import rodocp
from rodocp.rod.parameters import parameter_names, parameter_vector, topology

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "tests" / "data" / "parameter_reference.json").read_text())

_spec = importlib.util.spec_from_file_location("parameter_reference",
                                               ROOT / "tools" / "parameter_reference.py")
reference_tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(reference_tool)


def test_parameter_vector_names_every_entry_and_topology_ignores_parameters():
    robots = [reference_tool.drawn_robot(seed) for seed in range(3)]
    vectors = [parameter_vector(r) for r in robots]
    assert len(parameter_names(robots[0])) == vectors[0].size
    assert all(topology(r) == topology(robots[0]) for r in robots)
    assert len({r.spec_hash() for r in robots}) == 3  # provenance still tells them apart
    # every parameter drawn anew, except the zero pitch of the straight tendons
    same = [n for n, a, b in zip(parameter_names(robots[0]), vectors[0], vectors[1],
                                 strict=True) if a == b]
    assert same and all(n.endswith("turns_per_meter") for n in same)


# The reference topology is the suite's only one of its kind (helical and base-routed tendons,
# 12 + 10 nodes), and its three compiles took 220-260 s of a cold suite: by default the CasADi
# virtual machine evaluates the same parametric functions (7 s; that the C code and the VM agree
# is test_statics' test), and the compiled code is checked in the slow suite.
BACKENDS = [pytest.param("vm", id="vm"),
            pytest.param("compiled", id="compiled", marks=pytest.mark.slow)]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", sorted(REFERENCE, key=int))
def test_parametric_functions_equal_the_specialised_ones(seed, backend, monkeypatch):
    if backend == "vm":
        monkeypatch.setenv("RODOCP_NO_COMPILE", "1")
    robot = reference_tool.drawn_robot(int(seed))
    ref = REFERENCE[seed]
    shape = rodocp.solve_statics(robot, reference_tool.TENSIONS)
    # a solve: equal to the Newton tolerance (1e-9 on the residual)
    np.testing.assert_allclose(shape.positions, ref["statics"], rtol=0, atol=1e-9)
    tau = np.asarray(reference_tool.TENSIONS)
    for dynamics in ("full", "paper"):
        # the reference's layout (25d7163's default: 2 shooting intervals per segment)
        sim = rodocp.Simulator(robot.with_dynamics(dynamics), dt=0.01, intervals_per_segment=2)
        assert sim.compile_info["compiled"] == (backend == "compiled")
        r = ref[dynamics]
        x, hist = np.asarray(r["x"]), np.asarray(r["hist"])
        # the same functions: at the reference's own state, F ≈ 0 and ∂F/∂x to round-off
        F = sim._residual(x, tau, hist, sim.bdf.c0)[0]
        assert np.max(np.abs(F)) <= 1e-9 * max(1.0, np.max(np.abs(x)))  # Newton's tolerance
        J_ref = np.asarray(r["jacobian"])
        J = sim.residual_jacobian(x, tau, hist, sim.bdf.c0)
        assert np.max(np.abs(J - J_ref)) <= 1e-12 * np.max(np.abs(J_ref))
        sim.reset()
        for k in range(10):
            sim.step(tau * min(1.0, (k + 1) / 5))
        np.testing.assert_allclose(sim.positions, r["positions"], rtol=0, atol=1e-8)


def _write_variant(tmp_path: Path, youngs_modulus: float, offset: float) -> Path:
    """A TOML robot of tendon_1seg's topology (1 segment, 100 nodes, 3 straight tendons),
    whose compiled code the rest of the suite builds anyway, with its own parameters."""
    tendons = ", ".join(f"{{ offset = {offset!r}, angle = {a:.1f} }}" for a in (0, 120, 240))
    text = f"""
name = "variant"
[material]
youngs_modulus = {youngs_modulus!r}
radius = 0.001
[[segments]]
length = 0.4
nodes = 100
tendons = [{tendons}]
"""
    path = tmp_path / f"variant_{youngs_modulus:g}_{offset:g}.toml"
    path.write_text(text)
    return path


def test_an_edited_toml_reuses_the_compiled_code_and_bends_as_the_physics_says(tmp_path):
    base = rodocp.load_robot(_write_variant(tmp_path, 100e9, 0.008))
    assert topology(base) == topology(rodocp.load_robot("tendon_1seg"))
    first = rodocp.StaticsSolver(base)  # compiles this topology (or finds it cached)
    tip0 = first.solve([0.05, 0.0, 0.0]).tip_position
    stiffer = rodocp.load_robot(_write_variant(tmp_path, 200e9, 0.008))
    moved = rodocp.load_robot(_write_variant(tmp_path, 100e9, 0.012))
    for robot in (stiffer, moved):
        solver = rodocp.StaticsSolver(robot)
        assert solver.compile_info["cached"], "a parameter edit must not compile"
    tip_stiff = rodocp.StaticsSolver(stiffer).solve([0.05, 0.0, 0.0]).tip_position
    tip_moved = rodocp.StaticsSolver(moved).solve([0.05, 0.0, 0.0]).tip_position
    # a small load bends the rod as a constant-curvature arc, κ = τ d / EI: the deflection
    # halves with E doubled and grows 1.5x with the offset (3 % for the arc's non-linearity
    # and the tendon's compression)
    assert tip_stiff[0] / tip0[0] == pytest.approx(0.5, rel=0.03)
    assert tip_moved[0] / tip0[0] == pytest.approx(1.5, rel=0.03)
    rodocp.Simulator(base)
    assert rodocp.Simulator(stiffer).compile_info["cached"]
