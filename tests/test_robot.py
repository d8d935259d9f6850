"""Robot definitions: TOML schema, shipped models, Python API, validation messages."""

import math

import casadi as ca
import numpy as np
import pytest

import rodocp
from rodocp.robot import RobotDefinitionError, robot_from_dict


def test_paper_robots_match_design_values():
    for n in range(1, 6):
        robot = rodocp.load_robot(f"tendon_{n}seg")
        assert robot.num_segments == n and robot.num_tendons == 3 * n
        for seg in robot.segments:
            m = seg.material
            assert (seg.length, seg.nodes) == (1.0, 100)
            assert (m.youngs_modulus, m.density, m.radius) == (200e9, 8000.0, 0.001)
            assert [t.angle for t in seg.tendons] == [0.0, 120.0, 240.0]
            assert all(t.offset == 0.04 and t.span == "segment" for t in seg.tendons)
        assert robot.alpha == -0.2 and robot.gravity == (0.0, 0.0, 0.0)


def test_load_by_path_and_examples(tmp_path):
    names = rodocp.available_models()
    assert {"tendon_1seg", "tendon_5seg", "helical_2seg", "base_routed_2seg"} <= set(names)
    helical = rodocp.load_robot("helical_2seg")
    assert helical.segments[1].tendons[0].routing == "helical"
    base = rodocp.load_robot("base_routed_2seg")
    assert all(t.span == "base" for s in base.segments for t in s.tendons)
    f = tmp_path / "mine.toml"
    f.write_text('[[segments]]\nlength = 0.3\nnodes = 20\n'
                 '[[segments.tendons]]\noffset = 0.01\n')
    robot = rodocp.load_robot(f)
    assert robot.name == "mine" and robot.length == pytest.approx(0.3)


def test_segment_material_override():
    data = {"material": {"radius": 0.002},
            "segments": [{"length": 1.0, "youngs_modulus": 1e9}, {"length": 1.0}]}
    robot = robot_from_dict(data)
    assert robot.segments[0].material.youngs_modulus == 1e9
    assert robot.segments[0].material.radius == 0.002
    assert robot.segments[1].material.youngs_modulus == 200e9


def test_material_derived_quantities():
    m = rodocp.Material()
    assert m.second_moment == pytest.approx(math.pi * 1e-12 / 4)
    assert m.shear_modulus == pytest.approx(200e9 / 2.6)
    assert m.stiffness_matrix[2, 2] == pytest.approx(2 * m.shear_modulus * m.second_moment)


def test_custom_casadi_routing_and_hash():
    t = rodocp.Tendon(offset=0.01, routing=lambda s: ca.vertcat(0.01 + 0.01 * s, 0, 0))
    seg = rodocp.Segment(length=0.5, nodes=10, tendons=(t,))
    robot = rodocp.Robot(segments=(seg,), name="tapered")
    assert "expression" in robot.describe()["segments"][0]["tendons"][0]["routing"]
    other = rodocp.Robot(segments=(rodocp.Segment(length=0.5, nodes=10, tendons=(
        rodocp.Tendon(offset=0.01, routing=lambda s: ca.vertcat(0.01, 0, 0)),)),))
    assert robot.spec_hash() != other.spec_hash()


def test_routings_that_differ_in_the_12th_digit_are_different_robots():
    # issue #35: str(SX) prints ~6 digits, so both robots had one hash and one compiled code,
    # and the second ran the first one's physics
    def robot(c):
        tendon = rodocp.Tendon(offset=0.04, routing=lambda s: ca.vertcat(c * ca.cos(s), 0, 0))
        return rodocp.Robot(segments=(rodocp.Segment(length=0.3, nodes=6, tendons=(tendon,)),),
                            name="routed")

    a, b = robot(0.0400000000001), robot(0.0400000000002)
    assert str(ca.SX(0.0400000000001)) == str(ca.SX(0.0400000000002))
    assert a.spec_hash() != b.spec_hash()
    first, second = rodocp.StaticsSolver(a), rodocp.StaticsSolver(b)
    assert first.compile_info["hash"] != second.compile_info["hash"]
    # the same unknowns and tensions: the tendon moment differs by 1e-13 m × 5 N
    x = first.problem.curvature_guess(np.array([5.0]))
    residuals = [np.ravel(s._residual(x, [5.0])[0]) for s in (first, second)]
    assert not np.array_equal(*residuals)


def _write(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    return f


@pytest.mark.parametrize(("text", "match"), [
    ('[[segments]]\nlenght = 1.0\n', r"unknown key 'lenght'; did you mean 'length'\?"),
    ('nmae = "x"\n[[segments]]\nlength = 1.0\n', r"unknown key 'nmae'; did you mean 'name'\?"),
    ('[material]\nyoungs_modulos = 1e9\n[[segments]]\nlength = 1.0\n',
     r"\[material\].*did you mean 'youngs_modulus'"),
    ('[[segments]]\nlength = -1.0\n',
     r"segments\]\] #1.*invalid length = -1.0; expected a number > 0"),
    ('[[segments]]\nlength = 1.0\nnodes = 0\n', r"invalid nodes = 0; expected an integer >= 1"),
    ('[[segments]]\nlength = 1.0\n[[segments.tendons]]\noffset = 0.01\nrouting = "spiral"\n',
     r"invalid routing = 'spiral'; allowed: straight, helical"),
    ('[[segments]]\nlength = 1.0\n[[segments.tendons]]\noffset = 0.01\nspan = "all"\n',
     r"tendon #1.*invalid span = 'all'; allowed: segment, base"),
    ('[[segments]]\nlength = 1.0\n[[segments.tendons]]\nangle = 0.0\n', r"missing key 'offset'"),
    ('[[segments]]\nlength = 1.0\n[[segments.tendons]]\noffset = 0.01\nturns_per_meter = 2\n',
     r"turns_per_meter = 2; only allowed with routing = \"helical\""),
    ('[material]\npoisson_ratio = 0.7\n[[segments]]\nlength = 1.0\n',
     r"invalid poisson_ratio = 0.7; expected a number in \(-1, 0.5\)"),
    ('gravity = [0, 0]\n[[segments]]\nlength = 1.0\n',
     r"invalid gravity = \[0, 0\]; expected a list of 3 finite numbers"),
    ('[options]\nalpha = 0.3\n[[segments]]\nlength = 1.0\n', r"invalid alpha = 0.3"),
    ('[tip_load]\nforce = [1, 0, 0]\ntorque = [0, 0, 0]\n[[segments]]\nlength = 1.0\n',
     r"unknown key 'torque'"),
    ('name = "x"\n', r"invalid segments = None; expected at least one \[\[segments\]\]"),
    ('[[segments]\nlength = 1.0\n', r"malformed TOML"),
])
def test_invalid_toml_is_rejected_with_a_clear_message(tmp_path, text, match):
    f = _write(tmp_path, text)
    with pytest.raises(RobotDefinitionError, match=match) as info:
        rodocp.load_robot(f)
    assert str(f) in str(info.value)  # the message names the file


def test_unknown_model_and_missing_file():
    with pytest.raises(RobotDefinitionError, match=r"unknown model 'tendon_3sg'; did you mean"):
        rodocp.load_robot("tendon_3sg")
    with pytest.raises(RobotDefinitionError, match=r"robot file not found"):
        rodocp.load_robot("does/not/exist.toml")


def test_python_api_validation():
    with pytest.raises(RobotDefinitionError, match=r"invalid offset = 0; expected a number > 0"):
        rodocp.Tendon(offset=0)
    with pytest.raises(RobotDefinitionError, match=r"a routing function must return a 3-vector"):
        rodocp.Tendon(offset=0.01, routing=lambda s: ca.vertcat(s, s))
    with pytest.raises(RobotDefinitionError, match=r"a robot needs at least one segment"):
        rodocp.Robot(segments=())
    with pytest.raises(TypeError):
        rodocp.Robot(segments=(rodocp.Segment(length=1.0),), unknown_option=3)


def test_tension_validation():
    robot = rodocp.load_robot("tendon_1seg")
    with pytest.raises(ValueError, match=r"has 3 tendons, got 2 tensions"):
        robot.check_tensions([1, 2])
    with pytest.raises(ValueError, match=r"tendons can only pull"):
        robot.check_tensions([1, -2, 0])
    with pytest.raises(ValueError, match=r"tensions must be finite"):
        robot.check_tensions([1, float("nan"), 0])
