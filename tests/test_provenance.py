"""Results name the code that made them and hold no path of the machine that ran it (#35)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rodocp.provenance import ABSOLUTE_PATH, code_version, portable, portable_path

ROOT = Path(__file__).resolve().parent.parent


def committed_results() -> list[Path]:
    """Every JSON file and notebook of the repository (not of its virtual environments,
    caches or build folders)."""
    skip = {".git", ".venv", "venv", "build", "dist", "node_modules", "_build", ".pytest_cache"}
    return [p for p in ROOT.rglob("*") if p.suffix in (".json", ".ipynb")
            and not skip & set(p.relative_to(ROOT).parts) and ".egg-info" not in str(p)]


def texts(value):
    """Every string in a JSON value, except a notebook's base64 images."""
    if isinstance(value, dict):
        for k, v in value.items():
            if not k.startswith("image/"):
                yield from texts(v)
    elif isinstance(value, list):
        for v in value:
            yield from texts(v)
    elif isinstance(value, str):
        yield value


def test_no_committed_result_holds_an_absolute_path():
    files = committed_results()
    assert len(files) > 50  # studies, benchmarks, fixtures and notebooks
    offenders = {}
    for path in files:
        found = [m.group(0) for t in texts(json.loads(path.read_text()))
                 for m in ABSOLUTE_PATH.finditer(t)]
        if found:
            offenders[str(path.relative_to(ROOT))] = found[:3]
    assert not offenders, f"absolute paths (run python tools/portable_paths.py): {offenders}"


def test_the_path_pattern_finds_paths_and_not_units_or_fractions():
    found = [m.group(0) for m in ABSOLUTE_PATH.finditer(
        "--data /scratch/me/d in m/s, 1/3, E / (2 (1 + ν)), see ../models/x.toml "
        "or https://example.org/a/b; tmp C:/x /tmp/y.rrd")]
    assert found == ["/scratch/me/d", "/tmp/y.rrd"]


def test_portable_paths():
    data = "/scratch/me/rodocp-data"
    assert portable_path(f"{data}/1seg.zarr", data) == "DATA/1seg.zarr"
    assert portable_path(data, data) == "DATA"
    assert portable_path(ROOT / "studies" / "results" / "x.json") == "studies/results/x.json"
    assert portable_path("/tmp/tmpab12/run.rrd") == "…/run.rrd"
    record = {"command": f"shape_control.py --data {data} --results /tmp/s/res --targets 2",
              "log": f"{data}/shape_control_runs.jsonl", "units": "m/s", "n": 3}
    assert portable(record, data) == {
        "command": "shape_control.py --data DATA --results …/res --targets 2",
        "log": "DATA/shape_control_runs.jsonl", "units": "m/s", "n": 3}
    # a command's own --data folder, when the caller names none
    assert portable(f"x.py --data {data} --train {data}/a.zarr") == \
        "x.py --data DATA --train DATA/a.zarr"


def test_code_version_is_the_commit_of_the_source_that_runs():
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout: the version is the package's")
    code_version.cache_clear()  # read once per process: this process may be older than HEAD
    assert code_version().split("+")[0] == head.stdout.strip()


def test_every_run_log_line_names_its_commit_and_random_streams(tmp_path, monkeypatch):
    sys.path.insert(0, str(ROOT / "studies"))
    import common
    from common import run_logged

    # run_logged counts the process's runs for the next results file: not this test's
    monkeypatch.setattr(common, "_RUN_TIME", dict(common._RUN_TIME))

    log = tmp_path / "runs.jsonl"
    done = {}
    run_logged(_square, [(1,), (2,)], log, done, workers=1, describe=lambda r: "")
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [line["value"] for line in lines] == [1, 4]
    assert all(line["commit"] == code_version() for line in lines)
    assert all(line["random_streams"] == "disjoint" for line in lines)


def _square(item):
    return {"segments": 1, "controller": "x", "seed": item[0], "value": item[0] ** 2}


def _git(folder, *args):
    subprocess.run(["git", "-C", str(folder), *args], check=True, capture_output=True,
                   env={**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t",
                        "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"})


def test_an_edited_script_anywhere_in_the_repository_marks_the_commit_dirty(tmp_path):
    from rodocp.provenance import git_version

    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "__init__.py").write_text("")
    (tmp_path / "studies").mkdir()
    (tmp_path / "studies" / "study.py").write_text("x = 1\n")
    (tmp_path / "result.json").write_text("{}")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-qm", "first")
    assert git_version(tmp_path / "pkg") and "+dirty" not in git_version(tmp_path / "pkg")
    (tmp_path / "result.json").write_text('{"a": 1}')  # results are not code
    assert "+dirty" not in git_version(tmp_path / "pkg")
    (tmp_path / "studies" / "study.py").write_text("x = 2\n")  # outside the package
    assert git_version(tmp_path / "pkg").endswith("+dirty")


def test_a_copy_inside_another_projects_repository_records_no_commit(tmp_path, monkeypatch):
    import rodocp.provenance as provenance

    (tmp_path / "theirs.py").write_text("")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", "theirs.py")
    _git(tmp_path, "commit", "-qm", "their project")
    copy = tmp_path / "venv" / "site-packages" / "rodocp"  # untracked there
    copy.mkdir(parents=True)
    (copy / "__init__.py").write_text("")
    assert provenance.git_version(copy) is None
    monkeypatch.setattr(provenance, "_PACKAGE", copy)
    provenance.code_version.cache_clear()
    try:
        assert provenance.code_version().startswith("rodocp ")
    finally:
        provenance.code_version.cache_clear()
