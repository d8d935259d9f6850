"""The committed study results are what the repository's code computes (issue #28).

The fitted models behind the cheapest committed cell of the control-quality study (1 segment,
the paper's dynamics, realistic scenario: one model per true robot, ``tests/data/
control_quality_disjoint``) are shipped as fixtures. The default suite re-runs two of that cell's
targets with them and checks the committed per-target final errors, so that edited or stale
JSON fails a test; a slow test re-collects a true robot's data set, refits, and checks that
the model equals the fixture. The same for the Koopman MPC studies' cheapest cell (1 segment;
the projected and the unprojected Δu model fitted on the 480 training trajectories, for each
dynamics: ``tests/data/full_physics_1seg``, ``tests/data/paper_1seg``): koopman_vs_nmpc and
shape_control re-run two targets per controller; offset_free's and sample_trajectories'
figures are checked against shape_control's runs (the same log, or the same controller,
robot and seeds).

Each re-run draws its targets, noise and true robots with the random-stream layout that the
committed file records (none: made before issue #35, the overlapping layout), so that a cell
made before the streams were separated is still checked against the code that can make it.
"""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).parent / "data" / "control_quality_disjoint"
sys.path.insert(0, str(ROOT / "studies"))

from common import (  # noqa: E402
    RESULTS_BY_DYNAMICS,
    STREAMS_VARIABLE,
    random_streams,
    run_layout,
    study_robot,
)

from rodocp.compare import controllers, paper  # noqa: E402
from rodocp.compare.data import ensure_true_data, ensure_true_model, true_model_file  # noqa: E402
from rodocp.compare.runs import run_target  # noqa: E402
from rodocp.compare.world import TRUE_ROBOTS, world  # noqa: E402


@pytest.fixture(autouse=True)
def _streams_of_the_committed_results(monkeypatch):
    """Every re-run below draws with the layout of the file it checks (study_results)."""
    _LAYOUT["monkeypatch"] = monkeypatch
    yield
    _LAYOUT.clear()


_LAYOUT: dict = {}


DISJOINT = "disjoint_streams"
"""The subfolder of a dynamics' results that holds the cells re-run with the disjoint random
streams (issue #35), beside the files made before with the overlapping ones."""


def study_results(name: str, dynamics: str = "full", folder: str = "") -> dict:
    """A study's committed results JSON, where the study writes it for ``dynamics`` (or in its
    ``folder`` there); the study code run from here on draws with the file's random-stream
    layout."""
    path = RESULTS_BY_DYNAMICS[dynamics] / folder / f"{name}.json"
    results = json.loads(path.read_text())
    assert results["dynamics"] == dynamics
    if "monkeypatch" in _LAYOUT:
        _LAYOUT["monkeypatch"].setenv(STREAMS_VARIABLE, run_layout(results))
    return results


#: the true robots' models of each committed control-quality cell, by its results folder (the
#: headline re-run of issue #45 replaced the overlapping layout's file and its fixtures)
TRUE_MODELS = {"": FIXTURES}


def committed(folder: str = "") -> dict:
    results = study_results("control_quality_realistic", "paper", folder)
    assert results["scenario"]["name"] == "realistic"
    return results


def fixture_data(tmp_path: Path, trajectories: int, models: Path = FIXTURES) -> Path:
    """A data folder laid out as the study's, holding the fixture models only."""
    for k in range(TRUE_ROBOTS):
        w = world("realistic", k, random_streams=random_streams())
        path = true_model_file(tmp_path, w.true_robot(study_robot(1, "paper")), w, trajectories)
        path.parent.mkdir(parents=True, exist_ok=True)
        for suffix in (".npz", ".json"):  # a model is its matrices and its provenance
            shutil.copy(models / f"true{k}_1seg{suffix}", path.with_suffix(suffix))
    return tmp_path


@pytest.mark.parametrize("folder", list(TRUE_MODELS))
@pytest.mark.parametrize("controller", [controllers.KOOPMAN, controllers.OFFSET_FREE])
def test_committed_control_quality_figures_are_what_the_code_computes(controller, folder,
                                                                      tmp_path):
    results = committed(folder)
    trajectories = results["protocol"]["data"]["trajectories"]
    data = fixture_data(tmp_path, trajectories, TRUE_MODELS[folder])
    row = results["table"]["tendon_1seg"][controller]
    by_seed = dict(zip(row["seeds"], row["final_rms_mm"], strict=True))
    for seed in (0, 1):  # true robots 0 and 1
        w = world("realistic", seed, random_streams=random_streams())
        run = run_target(data, study_robot(1, "paper"), controller, seed, results["steps"], w,
                         trajectories)
        assert run["error"] is None
        assert run["final_rms_mm"] == pytest.approx(by_seed[seed], rel=1e-4, abs=1e-4)


@pytest.mark.slow
def test_recollected_data_refit_to_the_fixture_model(tmp_path):
    from rodocp.koopman import KoopmanModel

    fixture = KoopmanModel.load(FIXTURES / "true0_1seg.npz")
    trajectories = fixture.provenance["trajectories"]
    committed()  # the fixture's true robot and noise are those of the committed cell
    w = world("realistic", 0, random_streams=random_streams())
    plant = w.true_robot(study_robot(1, "paper"))
    ensure_true_data(tmp_path, plant, w, trajectories, workers=2)
    model = ensure_true_model(tmp_path, plant, w, trajectories)
    assert model.provenance["dataset_robot_hash"] == fixture.provenance["dataset_robot_hash"]
    np.testing.assert_allclose(model.A, fixture.A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.B, fixture.B, rtol=1e-9, atol=1e-12)


# -- the Koopman MPC studies: 1 segment, the Δu models fitted on the 480 training trajectories --
FIXTURE_MODELS = {"full": Path(__file__).parent / "data" / "full_physics_1seg",
                  "paper": Path(__file__).parent / "data" / "paper_1seg"}
MODELS_1SEG = ("koopman_1seg_delta_on_ls", "koopman_1seg_delta_off_ls")  # projected, not


def fixture_models(tmp_path: Path, dynamics: str) -> Path:
    """A data folder laid out as the studies', holding the fixture models only."""
    models = tmp_path / "models"
    models.mkdir()
    for name in MODELS_1SEG:
        for suffix in (".npz", ".json"):  # a model is its matrices and its provenance
            shutil.copy(FIXTURE_MODELS[dynamics] / f"{name}{suffix}", models / f"{name}{suffix}")
    return tmp_path


@pytest.mark.parametrize(("dynamics", "folder"),
                         [("full", ""), ("paper", ""), ("paper", "disjoint_streams")])
def test_committed_koopman_vs_nmpc_figures_are_what_the_code_computes(dynamics, folder,
                                                                      tmp_path):
    import koopman_vs_nmpc

    results = study_results("koopman_vs_nmpc", dynamics, folder)
    assert all("from_earlier_log" not in row for rows in results["table"].values()
               for row in rows.values())
    row = results["table"]["tendon_1seg"]["Koopman MPC"]
    assert row["completed_runs"] == row["runs"]  # so final_mse lines up with seeds
    by_seed = dict(zip(row["seeds"], row["final_mse"], strict=True))
    data = fixture_models(tmp_path, dynamics)
    for seed in (0, 1):
        run = koopman_vs_nmpc._run((str(data), 1, "Koopman MPC", seed, results["steps"],
                                    dynamics))
        assert run["error"] is None
        assert run["mse"][-1] == pytest.approx(by_seed[seed], rel=1e-4)


SHAPE_CONTROLLERS = [*paper.PAPER_CONTROLLERS, paper.FEEDFORWARD,
                     "projected, Q = 20 I, offset-free", "projected, Q = 20 I, pregain"]
PAPER_ONLY = ["projected, weighted Q, offset-free", "projected, Q = 20 I, tuned R",
              "projected, weighted Q, tuned R", "projected, weighted Q, tuned R, offset-free"]


@pytest.mark.parametrize("folder", ["", DISJOINT])
@pytest.mark.parametrize(("dynamics", "controller"),
                         [("full", c) for c in SHAPE_CONTROLLERS]
                         + [("paper", c) for c in SHAPE_CONTROLLERS + PAPER_ONLY])
def test_committed_shape_control_figures_are_what_the_code_computes(dynamics, controller,
                                                                    folder, tmp_path):
    import shape_control

    from rodocp.koopman import KoopmanModel

    results = study_results("shape_control", dynamics, folder)
    for name in MODELS_1SEG:  # the descriptions are the models' own
        model = KoopmanModel.load(FIXTURE_MODELS[dynamics] / f"{name}.npz")
        assert results["models"][name] == model.describe()
    row = results["table"]["tendon_1seg"][controller]
    by_seed = dict(zip(row["seeds"], row["final_mse"], strict=True))
    data = fixture_models(tmp_path, dynamics)
    for seed in (0, 1):
        run = shape_control.run_koopman_target((str(data), 1, controller, seed,
                                                results["steps"], None, dynamics))
        assert run["error"] is None
        assert run["mse"][-1] == pytest.approx(by_seed[seed], rel=1e-4)


@pytest.mark.parametrize("dynamics", ["full", "paper"])
def test_committed_offset_free_figures_are_the_shape_control_runs(dynamics):
    """offset_free summarizes runs of shape_control's log: its per-target figures are those
    the re-run test above checks."""
    shape = study_results("shape_control", dynamics)["table"]["tendon_1seg"]
    entry = study_results("offset_free", dynamics)["table"]["tendon_1seg"]
    for controller, row in entry["rows"].items():
        by_seed = dict(zip(shape[controller]["seeds"], shape[controller]["final_mse"],
                           strict=True))
        assert row["final_mse"] == [by_seed[s] for s in entry["seeds"]]
        assert row["median_final_mse"] == pytest.approx(np.median(
            [f for f in row["final_mse"] if f is not None]), rel=1e-12)


def test_committed_sample_trajectories_are_the_shape_control_runs():
    """sample_trajectories drives shape_control's robots with its "projected, Q = 20 I"
    controller to the same seeded targets: the figures must agree to the solver's tolerance."""
    import sample_trajectories

    samples = study_results("sample_trajectories")
    shape = study_results("shape_control")["table"]
    assert samples["controller"] == sample_trajectories.CONTROLLER
    for run in samples["runs"]:
        row = shape[run["robot"]][sample_trajectories.CONTROLLER]
        by_seed = dict(zip(row["seeds"], row["final_mse"], strict=True))
        assert run["final_mse"] == pytest.approx(by_seed[run["seed"]], rel=1e-4)


@pytest.mark.parametrize("controller", ["projected, Q = 20 I", "projected, weighted Q"])
def test_committed_mpc_tuning_figures_are_what_the_code_computes(controller, tmp_path):
    """The paper-dynamics 1-segment tuning result: the best grid point's median reduction,
    re-run on all its tuning targets (the median needs every one)."""
    import mpc_tuning

    results = study_results("mpc_tuning", "paper")
    best = results["best"]["tendon_1seg"][controller]
    data = fixture_models(tmp_path, "paper")
    reductions = []
    for seed in results["seeds"]:
        run = mpc_tuning._run((str(data), 1, controller, best["r"], best["horizon"], seed,
                               results["steps"], "paper"))
        reductions.append(run["reduction"])
    assert len(reductions) == best["runs"]
    # the reduction divides by a final MSE of ~4e-7 m² (r = 0.03): solver-tolerance changes
    # of that MSE reach 2e-4 relative (0.1 µm in RMS)
    assert np.median(reductions) == pytest.approx(best["median_reduction"], rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("dynamics", ["full", "paper"])
def test_recollected_data_refit_to_the_1seg_fixture_models(dynamics, tmp_path):
    from rodocp.collect import CollectionSettings, collect
    from rodocp.koopman import KoopmanModel

    fixtures = [KoopmanModel.load(FIXTURE_MODELS[dynamics] / f"{name}.npz")
                for name in MODELS_1SEG]
    p = fixtures[0].provenance
    robot = study_robot(1, dynamics)
    collect(robot, tmp_path / "1seg.zarr", CollectionSettings(
        trajectories=p["trajectories"], steps=p["dataset_steps"], seed=p["dataset_seed"]),
        workers=2, progress=False)
    for projection, fixture in zip((True, False), fixtures, strict=True):
        model = paper.ensure_model(tmp_path, robot, projection)
        assert model.provenance["dataset_robot_hash"] == fixture.provenance["dataset_robot_hash"]
        np.testing.assert_allclose(model.A, fixture.A, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(model.B, fixture.B, rtol=1e-9, atol=1e-12)
