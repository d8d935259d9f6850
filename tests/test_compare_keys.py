"""A cached data set or model is the one its settings make (issue #45): every setting that
made it is in its key, a stale entry is refused, and a resume names each changed setting."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

import rodocp
from rodocp.compare import controllers as ctl
from rodocp.compare import data as cache
from rodocp.compare import settings as fixed
from rodocp.compare.comparison import ComparisonSettings, fixed_settings
from rodocp.compare.world import world
from rodocp.random_streams import OVERLAPPING

ROBOT = rodocp.load_robot("tendon_1seg")


def paths(w=None, trajectories: int = 6):
    w = w or world("realistic", 0)
    plant = w.true_robot(ROBOT)
    return (cache.data_path("D", plant, w, trajectories),
            *(cache.true_model_file("D", plant, w, trajectories, kind)
              for kind in cache.MODEL_KINDS))


def test_every_collection_setting_is_in_the_data_key(monkeypatch):
    before = paths()
    w = world("noisy", 0)  # one plant (the nominal robot) in both layouts: only the key differs
    assert paths(w)[0] != paths(replace(w, random_streams=OVERLAPPING))[0]
    assert paths(replace(w, noise_mm=0.2))[0] != paths(w)[0]
    assert paths(trajectories=7)[0] != before[0]
    monkeypatch.setattr(cache, "DATA_STEPS", 100)
    assert paths()[0] != before[0]


@pytest.mark.parametrize("setting, value", [
    ((fixed.KOOPMAN_MODEL_SETTINGS["lifting"], "delays"), 3),
    ((fixed.KOOPMAN_MODEL_SETTINGS, "alpha"), 1e-3),
    ((fixed.STRAIN_MODEL_SETTINGS, "modes"), 4),
    ((fixed.STRAIN_MODEL_SETTINGS, "ridge"), 1e-5),
    ((fixed.RECOLLECTION_SETTINGS, "loops"), 31),
    ((ctl.STRAIN_RTI_SETTINGS, "r"), 31.0),
])
def test_every_model_setting_is_in_the_model_key(monkeypatch, setting, value):
    before = dict(zip(("data", *cache.MODEL_KINDS), paths(), strict=True))
    where, key = setting
    monkeypatch.setitem(where, key, value)
    after = dict(zip(("data", *cache.MODEL_KINDS), paths(), strict=True))
    assert after["data"] == before["data"]  # the data do not change
    changed = {kind for kind in cache.MODEL_KINDS if after[kind] != before[kind]}
    made_from = {"koopman": {"koopman"}, "strain": {"strain", "strain-dagger"},
                 "recollection": {"strain-dagger"}, "rti": {"strain-dagger"}}
    expected = (made_from["koopman"] if where in (fixed.KOOPMAN_MODEL_SETTINGS,
                                                  fixed.KOOPMAN_MODEL_SETTINGS["lifting"])
                else made_from["strain"] if where is fixed.STRAIN_MODEL_SETTINGS
                else made_from["recollection"])
    assert changed == expected


def test_a_data_set_made_with_other_settings_is_refused(tmp_path, monkeypatch):
    from rodocp.dataset import DatasetError

    w = world("ideal", 0)
    path = cache.ensure_true_data(tmp_path, ROBOT, w, 4)
    real = cache.collection_settings
    monkeypatch.setattr(cache, "collection_settings",  # same key, other stored settings
                        lambda w, n: replace(real(w, n), u_max=7.0))
    monkeypatch.setattr(cache, "data_path", lambda *args: path)
    with pytest.raises(DatasetError, match="other settings"):
        cache.ensure_true_data(tmp_path, ROBOT, w, 4)


def test_a_resume_names_every_setting_that_changed(monkeypatch):
    settings = ComparisonSettings(targets=2, steps=30, trajectories=6)
    before = fixed_settings(ROBOT, settings)
    # targets and controllers only add runs
    assert fixed_settings(ROBOT, replace(settings, targets=5)) == before
    monkeypatch.setitem(ctl.MPC_SETTINGS, "r", 100.0)
    monkeypatch.setitem(fixed.STRAIN_MODEL_SETTINGS, "modes", 5)
    after = fixed_settings(ROBOT, replace(settings, steps=31))
    changed = sorted(k for k in before if before[k] != after[k])
    assert changed == ["protocol.koopman_mpc.r", "protocol.strain_model.modes", "steps"]


def test_a_resume_with_other_settings_is_refused_with_their_names(tmp_path, monkeypatch):
    from rodocp.compare.comparison import LOG, ComparisonError, _check_out

    settings = ComparisonSettings(targets=2, steps=30, trajectories=6)
    _check_out(tmp_path, ROBOT, settings, False, False, "compare")
    (tmp_path / LOG).write_text("")
    monkeypatch.setitem(ctl.MPC_SETTINGS, "r", 100.0)
    with pytest.raises(ComparisonError, match=r"protocol\.koopman_mpc\.r: 300\.0 before, "
                                              r"100\.0 now"):
        _check_out(tmp_path, ROBOT, settings, True, True, "demo")  # not the demo's: kept
    assert (tmp_path / LOG).is_file()
    assert json.loads((tmp_path / "settings.json").read_text())["written_by"] == "compare"
