import re
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")


@pytest.fixture(autouse=True)
def _seed():
    np.random.seed(12345)  # noqa: NPY002 - seeds any legacy global-state use


@pytest.fixture
def rng():
    return np.random.default_rng(2024)


def verify_rrd(*paths: Path) -> None:
    """Check ``paths`` with Rerun's own verifier (``rerun rrd verify``).

    The verifier exits 0 also for a file it does not recognise as a recording ("0 files
    verified"), so the count of verified files is checked as well.
    """
    proc = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "verify",
                           *map(str, paths)], capture_output=True, text=True, timeout=120)
    output = proc.stdout + proc.stderr
    verified = re.search(r"(\d+) files? verified without error", output)
    assert proc.returncode == 0 and verified and int(verified.group(1)) == len(paths), (
        f"rerun rrd verify failed on {[str(p) for p in paths]}:\n{output}")


@pytest.fixture(autouse=True)
def _verify_written_rrd_files(request):
    """Every .rrd a test writes into its tmp_path must pass Rerun's verifier."""
    yield
    tmp = request.node.funcargs.get("tmp_path") if hasattr(request.node, "funcargs") else None
    if tmp is None:
        return
    files = sorted(Path(tmp).rglob("*.rrd"))
    if files:
        verify_rrd(*files)


# -- a robot the package does not ship (issue #27), for the command-line tests --------------
NEW_ROBOT = """
name = "nitinol_1seg"
gravity = [0.0, -9.81, 0.0]

[material]
youngs_modulus = 60e9
poisson_ratio = 0.33
density = 6450.0
radius = 0.0012
bending_damping = 4e-4

[[segments]]
length = 0.6
nodes = 100
tendons = [{ offset = 0.012, angle = 10.0 }, { offset = 0.015, angle = 130.0 },
           { offset = 0.012, angle = 250.0 }]
"""


@pytest.fixture
def robot_toml(tmp_path):
    """The TOML file of :data:`NEW_ROBOT`: a nitinol rod of tendon_1seg's topology."""
    path = tmp_path / "nitinol_1seg.toml"
    path.write_text(NEW_ROBOT)
    return path


def run(argv, capsys) -> tuple[int, str, str]:
    """``rodocp ARGV`` in this process: (exit status, stdout, stderr)."""
    from rodocp.cli import main

    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err
