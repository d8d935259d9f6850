"""The committed study results are what the repository's code computes (issue #28).

The fitted models behind the cheapest committed cell of the control-quality study (1 segment,
the paper's dynamics, realistic scenario: one model per true robot, ``tests/data/
control_quality``) are shipped as fixtures. The default suite re-runs two of that cell's
targets with them and checks the committed per-target final errors, so that edited or stale
JSON fails a test; a slow test re-collects a true robot's data set, refits, and checks that
the model equals the fixture. The same for koopman_vs_nmpc's cheapest cell (1 segment, full
physics, the Koopman MPC's model fitted on the 480 training trajectories,
``tests/data/koopman_vs_nmpc``).
"""

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).parent / "data" / "control_quality"
RESULTS = ROOT / "studies" / "results" / "paper_dynamics" / "control_quality_realistic.json"
sys.path.insert(0, str(ROOT / "studies"))

import protocol  # noqa: E402


def committed() -> dict:
    results = json.loads(RESULTS.read_text())
    assert results["scenario"]["name"] == "realistic" and results["dynamics"] == "paper"
    return results


def fixture_data(tmp_path: Path, trajectories: int) -> Path:
    """A data folder laid out as the study's, holding the fixture models only."""
    for k in range(protocol.TRUE_ROBOTS):
        w = protocol.world("realistic", k)
        path = protocol.true_model_file(tmp_path, 1, "paper", w, trajectories)
        path.parent.mkdir(parents=True, exist_ok=True)
        for suffix in (".npz", ".json"):  # a model is its matrices and its provenance
            shutil.copy(FIXTURES / f"true{k}_1seg{suffix}", path.with_suffix(suffix))
    return tmp_path


@pytest.mark.parametrize("controller", [protocol.KOOPMAN, protocol.OFFSET_FREE])
def test_committed_control_quality_figures_are_what_the_code_computes(controller, tmp_path):
    results = committed()
    trajectories = results["protocol"]["data"]["trajectories"]
    data = fixture_data(tmp_path, trajectories)
    row = results["table"]["tendon_1seg"][controller]
    by_seed = dict(zip(row["seeds"], row["final_rms_mm"], strict=True))
    for seed in (0, 1):  # true robots 0 and 1
        w = protocol.world("realistic", seed)
        run = protocol.run_target(data, 1, "paper", controller, seed, results["steps"], w,
                                  trajectories)
        assert run["error"] is None
        assert run["final_rms_mm"] == pytest.approx(by_seed[seed], rel=1e-4, abs=1e-4)


@pytest.mark.slow
def test_recollected_data_refit_to_the_fixture_model(tmp_path):
    from rodocp.koopman import KoopmanModel

    fixture = KoopmanModel.load(FIXTURES / "true0_1seg.npz")
    trajectories = fixture.provenance["trajectories"]
    w = protocol.world("realistic", 0)
    protocol.ensure_true_data(tmp_path, 1, "paper", w, trajectories, workers=2)
    model = protocol.ensure_true_model(tmp_path, 1, "paper", w, trajectories)
    assert model.provenance["dataset_robot_hash"] == fixture.provenance["dataset_robot_hash"]
    np.testing.assert_allclose(model.A, fixture.A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.B, fixture.B, rtol=1e-9, atol=1e-12)


# -- koopman_vs_nmpc: the full physics, 1 segment, the Koopman MPC's model (480 trajectories) --
KVN_RESULTS = ROOT / "studies" / "results" / "koopman_vs_nmpc.json"
KVN_FIXTURE = Path(__file__).parent / "data" / "koopman_vs_nmpc"
KVN_MODEL = "koopman_1seg_delta_on_ls"


def kvn_data(tmp_path: Path) -> Path:
    """A data folder laid out as koopman_vs_nmpc's, holding the fixture model only."""
    models = tmp_path / "models"
    models.mkdir()
    for suffix in (".npz", ".json"):
        shutil.copy(KVN_FIXTURE / f"{KVN_MODEL}{suffix}", models / f"{KVN_MODEL}{suffix}")
    return tmp_path


def test_committed_koopman_vs_nmpc_figures_are_what_the_code_computes(tmp_path):
    import koopman_vs_nmpc

    results = json.loads(KVN_RESULTS.read_text())
    assert results["dynamics"] == "full"
    assert all("from_earlier_log" not in row for rows in results["table"].values()
               for row in rows.values())
    row = results["table"]["tendon_1seg"]["Koopman MPC"]
    assert row["completed_runs"] == row["runs"]  # so final_mse lines up with seeds
    by_seed = dict(zip(row["seeds"], row["final_mse"], strict=True))
    data = kvn_data(tmp_path)
    for seed in (0, 1):
        run = koopman_vs_nmpc._run((str(data), 1, "Koopman MPC", seed, results["steps"], "full"))
        assert run["error"] is None
        assert run["mse"][-1] == pytest.approx(by_seed[seed], rel=1e-4)


@pytest.mark.slow
def test_recollected_full_physics_data_refit_to_the_koopman_vs_nmpc_fixture(tmp_path):
    from rodocp.collect import CollectionSettings, collect
    from rodocp.koopman import KoopmanModel

    fixture = KoopmanModel.load(KVN_FIXTURE / f"{KVN_MODEL}.npz")
    p = fixture.provenance
    robot = protocol.study_robot(1, "full")
    collect(robot, tmp_path / "1seg.zarr", CollectionSettings(
        trajectories=p["trajectories"], steps=p["dataset_steps"], seed=p["dataset_seed"]),
        workers=2, progress=False)
    model = protocol.ensure_model(tmp_path, 1, True, dynamics="full")
    assert model.provenance["dataset_robot_hash"] == p["dataset_robot_hash"]
    np.testing.assert_allclose(model.A, fixture.A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(model.B, fixture.B, rtol=1e-9, atol=1e-12)
