"""The documentation site builds strictly (warnings are errors, every cross-reference
resolves), its API reference covers the public API, and its generated tables and the TOML
schema agree with the code and the results files."""

from __future__ import annotations

import dataclasses
import importlib
import re
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
sys.path.insert(0, str(ROOT / "tools"))

import docs_tables  # noqa: E402

#: the packages whose ``__all__`` the API reference must cover
PUBLIC_PACKAGES = ("rodocp", "rodocp.control", "rodocp.koopman", "rodocp.cli", "rodocp.compare")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-E", "-W", "--keep-going", "-q", "-b", "html",
         str(DOCS), str(out)], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0 and "WARNING" not in proc.stderr + proc.stdout, (
        f"the docs do not build cleanly:\n{proc.stderr}{proc.stdout}")
    return out


def documented_objects(site: Path) -> set[str]:
    """The Python objects in the site's inventory (objects.inv)."""
    raw = (site / "objects.inv").read_bytes()
    body = zlib.decompress(raw.split(b"\n", 4)[4]).decode()
    return {line.split(" ", 1)[0] for line in body.splitlines()
            if re.match(r"\S+ py:\w+ ", line)}


def test_docs_build_strictly_with_the_notebooks_and_their_outputs(site):
    for page in ("index", "robots", "data", "koopman", "control", "rerun", "physics",
                 "dynamics", "reproducing", "performance", "design", "api/index"):
        assert (site / f"{page}.html").is_file(), page
    tutorial = (site / "notebooks" / "02_koopman_mpc.html").read_text()
    assert "<img" in tutorial  # rendered with its stored figures


def test_api_reference_covers_every_public_name(site):
    documented = documented_objects(site)
    missing = []
    for package in PUBLIC_PACKAGES:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name)
            # where it is documented: its defining module, or for data (no __qualname__) any
            # rodocp module that holds the same object under that name
            names = {f"{package}.{name}"}
            if hasattr(obj, "__qualname__") and hasattr(obj, "__module__"):
                names.add(f"{obj.__module__}.{obj.__qualname__}")
            names |= {f"{m}.{name}" for m, mod in list(sys.modules.items())
                      if m.startswith("rodocp") and getattr(mod, name, None) is obj}
            if not names & documented:
                missing.append(f"{package}.{name}")
    assert not missing, f"not in the API reference: {missing}"


def schema_rows() -> set[tuple[str, str]]:
    """(table, key) of every row of the schema table in docs/robots.md."""
    text = (DOCS / "robots.md").read_text().split("## Schema", 1)[1].split("\n## ", 1)[0]
    rows = set()
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[1].startswith("`"):
            for key in re.findall(r"`([a-z_]+)`", cells[1]):
                rows.add((cells[0].strip("`"), key))
    return rows


def test_toml_schema_page_lists_exactly_the_keys_the_validator_accepts():
    from rodocp import robot

    expected = {("top level", k) for k in robot._TOP_KEYS}
    expected |= {("[material]", k) for k in robot._MATERIAL_KEYS}
    expected |= {("[[segments]]", k) for k in robot._SEGMENT_KEYS}
    expected |= {("[[segments.tendons]]", k) for k in robot._TENDON_KEYS}
    expected |= {("[tip_load]", k) for k in robot._TIP_KEYS}
    expected |= {("[options]", k) for k in robot._OPTION_KEYS}
    expected |= {("[dynamics]", k) for k in robot._DYNAMICS_KEYS}
    assert schema_rows() == expected


def test_toml_schema_page_gives_the_code_s_defaults():
    from rodocp.robot import Material, Robot, Segment, Tendon

    text = (DOCS / "robots.md").read_text().split("## Schema", 1)[1].split("\n## ", 1)[0]
    documented = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and re.fullmatch(r"`[a-z_]+`", cells[1]) and cells[2].startswith("`"):
            documented[cells[0].strip("`"), cells[1].strip("`")] = cells[2].strip("`")
    defaults = {("[material]", f.name): f.default for f in dataclasses.fields(Material)}
    defaults |= {("[[segments.tendons]]", f.name): f.default for f in dataclasses.fields(Tendon)
                 if f.default is not dataclasses.MISSING}
    defaults[("[[segments]]", "nodes")] = {f.name: f for f in
                                          dataclasses.fields(Segment)}["nodes"].default
    robot_fields = {f.name: f.default for f in dataclasses.fields(Robot)}
    defaults[("[options]", "alpha")] = robot_fields["alpha"]
    defaults[("[options]", "air_drag")] = robot_fields["air_drag"]
    defaults[("[dynamics]", "translational_inertia")] = robot_fields["translational_inertia"]
    defaults[("[dynamics]", "shear_coupling")] = robot_fields["shear_coupling"]
    for key, value in defaults.items():
        shown = documented[key]
        parsed = {"true": True, "false": False}.get(shown, shown.strip('"'))
        if isinstance(value, bool):
            assert parsed is value, key
        elif isinstance(value, int | float):
            assert float(parsed) == value, key
        else:
            assert parsed == value, key


@pytest.mark.parametrize("page", sorted(docs_tables.BLOCKS), ids=lambda p: p.name)
def test_generated_tables_are_fresh(page):
    name, generate = docs_tables.BLOCKS[page]
    assert docs_tables.current_block(page.read_text(), name) == generate(), (
        f"{page.name}'s {name} table is stale: run python tools/docs_tables.py --write")


def test_the_performance_page_has_a_table_per_benchmark_with_short_cells_and_one_command():
    text = (DOCS / "performance.md").read_text()
    block = docs_tables.current_block(text, "performance")
    cells = [c.strip() for line in block.splitlines() if line.startswith("|")
             for c in line.strip().strip("|").split("|")]
    assert cells and max(len(c) for c in cells) <= docs_tables.CELL
    assert not any("python benchmarks/" in c for c in cells)  # commands go below the tables
    for path in docs_tables.BENCHMARKS.glob("*.json"):
        command = docs_tables.portable(docs_tables._benchmark(path.stem)["command"])
        assert block.count(f"`{command}`") == 1, path.stem
    for title, _ in docs_tables.PERFORMANCE_TOPICS:
        assert f"## {title}" in block


def test_a_long_cell_goes_on_below_in_its_own_column():
    lines = docs_tables.wrapped_rows(["short", "a, " * 40 + "end", "x"], width=30)
    assert len(lines) > 1 and all(len(c.strip()) <= 30 for line in lines
                                  for c in line.strip("|").split("|"))
    assert lines[0].endswith("| x |") and lines[1].endswith("|  |")
    assert "".join(line.split("|")[2] for line in lines).replace(" ", "") == (
        "a," * 40 + "end")
