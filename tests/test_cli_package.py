"""The command-line package: version, help examples, progress output into files."""

from __future__ import annotations

import argparse
import io
import shlex
import sys
from pathlib import Path

import pytest

import rodocp
from rodocp.cli import build_parser, main
from rodocp.progress import LineProgress, progress_bar


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"rodocp {rodocp.__version__}"


@pytest.mark.parametrize("name", ["statics", "simulate", "collect", "fit", "control", "compare",
                                  "demo"])
def test_every_command_has_examples_that_parse(name):
    parser = subcommands()[name]
    epilog = parser.epilog or ""
    assert epilog.startswith("examples:"), f"{name} --help has no examples"
    examples = [line.strip() for line in epilog.splitlines()[1:] if line.strip()]
    assert examples
    for example in examples:
        argv = shlex.split(example)
        assert argv[:2] == ["rodocp", name]
        args = build_parser().parse_args(argv[1:])  # exits on an unknown option
        assert args.command == name


def test_line_progress_prints_at_most_one_line_per_ten_percent(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert sum(1 for _ in progress_bar(range(1000), desc="work", unit="step")) == 1000
    lines = err.getvalue().splitlines()
    assert len(lines) == 10
    assert lines[0].startswith("work:  10% (100/1000 step")
    assert lines[-1].startswith("work: 100% (1000/1000 step")
    import numpy as np

    assert list(progress_bar(np.arange(3), desc="array")) == [0, 1, 2]  # no truth test


def test_line_progress_by_update_and_unknown_total(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    bar = progress_bar(total=3, desc="collect", unit="traj")
    assert isinstance(bar, LineProgress)
    for _ in range(3):
        bar.update(1)
    bar.close()
    assert len(err.getvalue().splitlines()) == 3  # 33 %, 67 %, 100 %: each passes a 10 % mark
    err.truncate(0)
    err.seek(0)
    with LineProgress(desc="rows", unit="row") as rows:
        rows.update(5)
    assert err.getvalue().splitlines() == [err.getvalue().splitlines()[0]]
    assert "(5 row" in err.getvalue()


def test_silent_and_forced_bar(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    assert list(progress_bar(range(5), progress=False)) == list(range(5))
    assert err.getvalue() == ""
    from tqdm import tqdm

    bar = progress_bar(range(5), progress="bar")
    assert isinstance(bar, tqdm)
    bar.close()
    with pytest.raises(ValueError, match="progress must be"):
        progress_bar(range(5), progress="yes")


def test_collect_into_a_file_writes_no_carriage_returns(tmp_path):
    import subprocess

    out = tmp_path / "d.zarr"
    log = tmp_path / "log.txt"
    with open(log, "w") as f:
        rc = subprocess.run(
            [sys.executable, "-m", "rodocp.cli", "collect", "tendon_1seg", "--trajectories",
             "3", "--steps", "5", "--out", str(out)], stdout=f, stderr=subprocess.STDOUT).returncode
    text = log.read_text()
    assert rc == 0, text
    assert "\r" not in text
    assert "collect tendon_1seg: 100% (3/3 traj" in text


@pytest.mark.parametrize("controller, name", [
    ("rti", "rti: NMPC by the real-time iteration (one Gauss–Newton QP per re-plan, osqp, "
            "sensitivities at every re-plan) on the nominal 5-node/segment rod model"),
    ("nmpc", "nmpc: NMPC by the real-time iteration (one Gauss–Newton QP per re-plan, osqp, "
             "sensitivities every 3 re-plans) on the nominal 5-node/segment rod model"),
    ("nmpc-ipopt", "nmpc-ipopt: NMPC by IPOPT (at most 10 iterations per re-plan) on the "
                   "nominal 5-node/segment rod model")])
def test_control_with_the_nmpc(tmp_path, capsys, controller, name):
    rrd = tmp_path / "nmpc.rrd"
    assert main(["control", "tendon_1seg", "--controller", controller, "--nmpc-nodes", "5",
                 "--steps", "20", "--save", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert name in out
    assert ("+ feedback" in out) == (controller != "nmpc-ipopt")
    assert rrd.stat().st_size > 1000  # and, as every .rrd of a test, rerun rrd verify passes


def test_the_installed_package_holds_every_subpackage():
    """``pip install .`` (not editable) ships every folder of rodocp: an explicit package
    list once left out rodocp.compare, and ``rodocp`` then failed at start."""
    import tomllib

    from setuptools import find_namespace_packages

    root = Path(__file__).resolve().parent.parent
    find = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"]["find"]
    shipped = set(find_namespace_packages(str(root), include=find["include"],
                                          exclude=find.get("exclude", ())))
    folders = {str(p.parent.relative_to(root)).replace("/", ".")
               for p in (root / "rodocp").rglob("*") if p.is_file()
               and p.suffix in (".py", ".toml", ".csv") and "__pycache__" not in p.parts}
    assert folders <= shipped, sorted(folders - shipped)


def test_control_with_the_learned_strain_model(capsys):
    from conftest import run

    model = Path(__file__).parent / "data" / "strain_model_tendon_1seg.npz"
    code, out, err = run(["control", "tendon_1seg", "--controller", "strain-rti",
                          "--strain-model", model, "--steps", "60", "--target-seed", "1"],
                         capsys)
    assert code == 0, err
    assert "strain-rti: real-time iteration (osqp) on the true robot's learned strain model" in out


def test_control_and_compare_build_their_controllers_from_one_table(monkeypatch):
    """One entry per controller: ``rodocp control`` offers every entry and builds it with the
    entry's settings (issue #45: the two commands named and tuned them apart)."""
    from rodocp.cli import build_parser
    from rodocp.compare import controllers as ctl

    sub = next(a for a in build_parser()._actions if isinstance(a.choices, dict))
    option = next(a for a in sub.choices["control"]._actions if "--controller" in
                  a.option_strings)
    assert tuple(option.choices) == tuple(ctl.ALIASES)
    built = {}

    def spy(settings, nominal, plant, target, model):
        built["settings"] = settings
        raise ValueError("stop here")  # nothing needs to run

    for short in ("nmpc", "nmpc-ipopt", "quasi-static", "rti-short"):
        e = ctl.entry(short)
        monkeypatch.setitem(ctl.CONTROLLERS, e.name,
                            ctl.ControllerEntry(e.short, e.name, e.settings, spy))
        assert main(["control", "tendon_1seg", "--controller", short, "--steps", "5"]) == 2
        assert built.pop("settings") == e.settings  # the comparison's, unchanged
    # an option that the controller has no setting for is refused, not ignored
    assert main(["control", "tendon_1seg", "--controller", "rti", "--max-iter", "3"]) == 2


def test_control_runs_the_nmpc_on_the_calibrated_robot_of_calibrated(tmp_path, monkeypatch):
    """``--calibrated TOML`` is the model of ``nmpc-calibrated`` (it asked for a strain model,
    which it does not use); the plant stays the nominal robot (here: no scenario)."""
    from dataclasses import replace

    import rodocp
    from rodocp.compare import controllers as ctl
    from rodocp.robot import robot_to_toml

    nominal = rodocp.load_robot("tendon_1seg")
    stiffer = replace(nominal.segments[0].material,
                      youngs_modulus=1.1 * nominal.segments[0].material.youngs_modulus)
    calibrated = nominal.with_changes(
        name="calibrated", segments=(replace(nominal.segments[0], material=stiffer),))
    path = tmp_path / "calibrated.toml"
    path.write_text(robot_to_toml(calibrated))
    built = {}

    def spy(settings, nominal, plant, target, model):
        built.update(nominal=nominal, plant=plant, model=model)
        raise ValueError("stop here")  # nothing needs to run

    e = ctl.entry("nmpc-calibrated")
    monkeypatch.setitem(ctl.CONTROLLERS, e.name,
                        ctl.ControllerEntry(e.short, e.name, e.settings, spy,
                                            data_driven=True, model=e.model))
    assert main(["control", "tendon_1seg", "--controller", "nmpc-calibrated", "--calibrated",
                 str(path), "--steps", "5"]) == 2
    assert built["model"].segments[0].material.youngs_modulus == stiffer.youngs_modulus
    assert built["plant"].spec_hash() == nominal.spec_hash()
