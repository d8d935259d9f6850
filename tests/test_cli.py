"""The command line: outputs, Rerun files, and one-line errors with non-zero exit."""

import numpy as np
import pytest

from rodocp.cli import main
from rodocp.viz.rerun_log import read_backbones


def test_statics_cli_writes_figure_and_rrd(tmp_path, capsys):
    png, rrd = tmp_path / "shape.png", tmp_path / "shape.rrd"
    assert main(["statics", "tendon_2seg", "--tensions", "2,0,0,0,3,0",
                 "--plot", str(png), "--save", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert "tip = [" in out and "ms" in out
    assert png.stat().st_size > 1000
    backbones = read_backbones(rrd)
    assert list(backbones) == [0] and backbones[0].shape == (201, 3)


def test_simulate_cli_logs_one_backbone_per_step(tmp_path, capsys):
    rrd, png = tmp_path / "run.rrd", tmp_path / "tip.png"
    assert main(["simulate", "tendon_1seg", "--ramp-hold", "3", "--duration", "0.2",
                 "--save", str(rrd), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "20 steps" in out and "real-time factor" in out
    backbones = read_backbones(rrd)
    assert sorted(backbones) == list(range(21))  # the initial shape and one per step
    assert not np.allclose(backbones[20], backbones[0])
    assert png.exists()


@pytest.mark.parametrize(("argv", "match"), [
    (["statics", "tendon_9seg"], "unknown model 'tendon_9seg'; did you mean"),
    (["statics", "tendon_1seg", "--tensions", "1,2"], "has 3 tendons, got 2 tensions"),
    (["statics", "tendon_1seg", "--tensions", "1,-2,0"], "tendons can only pull"),
    (["statics", "tendon_1seg", "--tensions", "1,a,0"], "expected comma-separated numbers"),
    (["statics", "tendon_1seg", "--tensions", "1,nan,0"], "tensions must be finite"),
    (["statics", "tendon_1seg", "--plot", "shape.txt"], r"--plot: expected a file ending in"),
    (["simulate", "tendon_1seg", "--duration", "-1"], "--duration must be > 0"),
    (["simulate", "tendon_1seg", "--save", "x.zarr"], r"--save: expected a file ending in \.rrd"),
])
def test_cli_user_errors_are_one_line(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert __import__("re").search(match, err), err


def test_malformed_toml_cli(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[[segments]]\nlength = 1.0\nnodez = 3\n")
    assert main(["statics", str(f)]) == 2
    assert "did you mean 'nodes'" in capsys.readouterr().err
