"""Every command fails on bad input with one clear line on stderr, exit status 2, no traceback,
and no partly written output."""

from pathlib import Path

import numpy as np
import pytest

from rodocp.cli import main
from rodocp.koopman import KoopmanModel, Lifting


@pytest.fixture
def files(tmp_path):
    bad_zarr = tmp_path / "bad.zarr"
    bad_zarr.mkdir()
    (bad_zarr / "zarr.json").write_text("not json")
    lifting = Lifting(num_segments=1, points_per_segment=10, projection=True, delays=2)
    L = lifting.lifted_dim
    KoopmanModel(lifting, 0.5 * np.eye(L), np.zeros((L, 3))).save(tmp_path / "k1.npz")
    (tmp_path / "corrupt.npz").write_bytes(b"garbage")
    (tmp_path / "corrupt.json").write_text("{")
    (tmp_path / "bad.toml").write_text("name = 'x'\n[[segments]]\nlength = -1\n")
    # issue #45: it loaded, compiled, started collecting and ended in a 51-line traceback
    (tmp_path / "bare.toml").write_text("name = 'bare'\n[[segments]]\nlength = 0.5\n"
                                        "nodes = 20\n")
    return tmp_path


STRAIN_MODEL = Path(__file__).parent / "data" / "strain_model_tendon_1seg.npz"

CASES = [
    (["statics", "no_such_model"], "unknown model"),
    (["statics", "{tmp}/missing.toml"], "not found"),
    (["statics", "{tmp}/bad.toml"], "length"),
    (["statics", "tendon_1seg", "--tensions", "nan,0,0"], "finite"),
    (["statics", "tendon_1seg", "--tensions", "1,2"], "3 tendons"),
    (["statics", "tendon_1seg", "--tensions", "a,b,c"], "numbers"),
    (["statics", "tendon_1seg", "--tensions=-1,0,0"], ">= 0"),
    (["statics", "tendon_1seg", "--plot", "{tmp}/x.txt"], ".png"),
    (["simulate", "tendon_1seg", "--duration", "-1"], "duration"),
    (["collect", "tendon_1seg", "--trajectories", "0", "--out", "{tmp}/a.zarr"], "trajectories"),
    (["collect", "tendon_1seg", "--out", "{tmp}/a.txt"], ".zarr"),
    (["fit", "{tmp}/missing.zarr", "--out", "{tmp}/m.npz"], "not found"),
    (["fit", "{tmp}/bad.zarr", "--out", "{tmp}/m.npz"], "not a readable"),
    (["fit", "{tmp}/bad.zarr", "--out", "{tmp}/m.txt"], ".npz"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/missing.npz"], "cannot read"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/corrupt.npz"], "cannot read"),
    (["control", "tendon_2seg", "--koopman", "{tmp}/k1.npz"], "1 segments"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/k1.npz", "--horizon", "0"], "horizon"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/k1.npz", "--blocks", "1,x"], "--blocks"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/k1.npz", "--steps", "0"], "--steps"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/k1.npz", "--save", "{tmp}/r.txt"], ".rrd"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/k1.npz", "--target-tensions", "nan,1,1"],
     "finite"),
    (["control", "tendon_1seg", "--controller", "rti", "--target-tensions", "9,0,0"],
     "exceed --u-max 8 N (tendon 0)"),
    (["control", "tendon_1seg", "--controller", "quasi-static", "--target-curve",
      "{tmp}/missing.csv"], "not found"),
    (["control", "tendon_1seg", "--controller", "quasi-static", "--target-curve",
      "{tmp}/bad.toml"], "--target-curve"),
    (["control", "tendon_1seg", "--controller", "quasi-static", "--target-curve", "letter:Q"],
     "letter"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/k1.npz", "--offset-free", "2"],
     "offset_free"),
    (["control", "tendon_1seg", "--controller", "nmpc", "--nmpc-dt", "0.015"], "multiple"),
    (["control", "tendon_1seg", "--controller", "nmpc", "--nmpc-nodes", "0"], "nodes"),
    (["control", "tendon_1seg", "--controller", "nmpc-ipopt", "--max-iter", "0"], "max_iter"),
    (["control", "tendon_1seg", "--controller", "rti", "--nmpc-refresh", "0"], "refresh"),
    (["control", "tendon_1seg", "--koopman", "{tmp}/k1.npz", "--integral", "0"], "integral"),
    (["control", "tendon_1seg", "--controller", "strain-rti"], "--strain-model is required"),
    (["control", "tendon_1seg", "--controller", "strain-rti", "--strain-model",
      "{tmp}/missing.npz"], "cannot read"),
    (["control", "tendon_2seg", "--controller", "strain-rti", "--strain-model",
      str(STRAIN_MODEL)], "1 segments and 3 tendons, tendon_2seg has 2 and 6"),
    # a model of the other kind, and the calibrated robot's option (they had none)
    (["control", "tendon_1seg", "--controller", "strain-mechanical", "--strain-model",
      str(STRAIN_MODEL)], "is a strain model; --controller strain-mechanical needs a "
                          "strain-mechanical model"),
    (["control", "tendon_1seg", "--controller", "nmpc-calibrated"],
     "--calibrated is required"),
    (["control", "tendon_1seg", "--controller", "nmpc-calibrated", "--calibrated",
      "{tmp}/bad.toml"], "--calibrated: cannot read"),
    (["control", "tendon_1seg", "--controller", "nmpc-calibrated", "--calibrated",
      "tendon_2seg"], "has 2 segments and 6 tendons, tendon_1seg has 1 and 3"),
    (["demo", "--trajectories", "1"], "--trajectories"),
    # a robot nothing can control, and a scheduler nobody answers at (issue #45)
    (["collect", "{tmp}/bare.toml", "--out", "{tmp}/a.zarr"], "has no tendons"),
    (["control", "{tmp}/bare.toml", "--controller", "rti"], "has no tendons"),
    (["compare", "{tmp}/bare.toml", "--out", "{tmp}/c"], "has no tendons"),
    (["compare", "tendon_1seg", "--out", "{tmp}/c", "--scheduler", "tcp://127.0.0.1:1",
      "--scheduler-timeout", "1"], "cannot reach the Dask scheduler"),
    (["collect", "tendon_1seg", "--out", "{tmp}/a.zarr", "--scheduler", "tcp://127.0.0.1:1",
      "--scheduler-timeout", "1"], "cannot reach the Dask scheduler"),
    # every seed option (issue #35: a negative one ended in NumPy's traceback)
    (["collect", "tendon_1seg", "--seed", "-1", "--out", "{tmp}/a.zarr"], "--seed: expected"),
    (["collect", "tendon_1seg", "--scenario-seed", "-1", "--out", "{tmp}/a.zarr"],
     "--scenario-seed: expected"),
    (["control", "tendon_1seg", "--scenario", "realistic", "--scenario-seed", "-3",
      "--controller", "rti", "--target-seed", "1"], "--scenario-seed: expected an integer >= 0"),
    (["control", "tendon_1seg", "--controller", "rti", "--target-seed", "-1"],
     "--target-seed: expected an integer >= 0"),
    (["modes", "tendon_1seg", "--target-seed", "-1"], "--target-seed: expected an integer >= 0"),
]


def test_every_seed_option_is_among_the_cases():
    from rodocp.cli import build_parser

    def seeds(parser, prefix=()):
        for action in parser._actions:
            if action.choices and isinstance(action.choices, dict):  # sub-commands
                for name, sub in action.choices.items():
                    yield from seeds(sub, (*prefix, name))
            for option in action.option_strings:
                if option == "--seed" or option.endswith("-seed"):
                    yield (*prefix, option)

    tested = {(argv[0], a) for argv, _ in CASES for a in argv if a.endswith("seed")}
    assert set(seeds(build_parser())) == tested


@pytest.mark.parametrize("argv, message", CASES, ids=[" ".join(c[0][:3]) for c in CASES])
def test_bad_input_fails_with_one_line(files, capsys, argv, message):
    before = set(files.rglob("*"))
    argv = [a.replace("{tmp}", str(files)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert message in err and "Traceback" not in err
    assert set(files.rglob("*")) == before  # nothing written


def test_unknown_option_exits_with_usage(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["statics", "tendon_1seg", "--bogus"])
    assert exc.value.code == 2
    assert "unrecognized arguments: --bogus" in capsys.readouterr().err
