"""Write the tutorial notebooks, executed, with their outputs (the source of truth is this
file: run it after editing; the docs render the stored outputs).

    python tools/make_notebooks.py              # write and execute all
    python tools/make_notebooks.py --no-execute # write the cells only

``tests/test_notebooks.py`` executes each notebook and fails when the committed copy's cells
differ from this file's or it lacks the outputs a fresh run gives.
"""

from pathlib import Path

import nbformat as nbf

HERE = Path(__file__).resolve().parent.parent / "notebooks"


def notebook(cells):
    nb = nbf.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.cells = [nbf.v4.new_markdown_cell(c[1]) if isinstance(c, tuple) else
                nbf.v4.new_code_cell(c) for c in cells]
    return nb


def md(text):
    """A markdown cell (plain strings are code cells)."""
    return ("markdown", text)


ROBOT = [
    md("# Defining a new robot\n\nA tendon-driven robot in a TOML file and the same kind of "
       "robot in Python with a tendon routing given as a CasADi expression of arclength; its "
       "static shape; and a short dynamic rollout."),
    "import numpy as np, casadi as ca, matplotlib.pyplot as plt, tempfile, pathlib\nimport rodocp",
    md("## In TOML\n\nEvery key is validated when the file is loaded (unknown keys suggest the "
       "nearest valid one). This robot has the topology of the shipped `tendon_2seg` (2 "
       "segments of 100 nodes, 3 straight tendons each) with its own lengths, offsets and "
       "angles, so it compiles nothing: it reuses that robot's compiled code."),
    '''toml = """
name = "my_two_segment_robot"
[material]
radius = 0.001
[[segments]]
length = 0.5
nodes = 100
tendons = [{ offset = 0.02, angle = 0.0 }, { offset = 0.02, angle = 120.0 },
           { offset = 0.02, angle = 240.0 }]
[[segments]]
length = 0.4
nodes = 100
tendons = [{ offset = 0.015, angle = 60.0 }, { offset = 0.015, angle = 180.0 },
           { offset = 0.015, angle = 300.0 }]
"""
path = pathlib.Path(tempfile.mkdtemp()) / "my_robot.toml"
path.write_text(toml)
robot = rodocp.load_robot(path)
print(robot.name, robot.num_segments, "segments,", robot.num_tendons, "tendons")''',
    '''shape = rodocp.solve_statics(robot, [1.0, 0.0, 0.0, 0.5, 0.0, 0.0])
print("tip:", shape.tip_position.round(4))
plt.plot(shape.positions[:, 0], shape.positions[:, 2]); plt.axis("equal"); plt.xlabel("x [m]"); plt.ylabel("z [m]");''',
    md("## In Python, with a symbolic routing\n\nA tendon whose offset shrinks linearly "
       "along the segment, r(s) = (0.02 − 0.01 s, 0, 0): the routing is any CasADi "
       "expression of the tendon's arclength s."),
    '''tendon = rodocp.Tendon(offset=0.02, routing=lambda s: ca.vertcat(0.02 - 0.01 * s, 0, 0))
tapered = rodocp.Robot(name="tapered", segments=(rodocp.Segment(length=1.0, nodes=100, tendons=(tendon,)),))
s_tapered = rodocp.solve_statics(tapered, [2.0])
straight = rodocp.Robot(name="straight", segments=(rodocp.Segment(length=1.0, nodes=100, tendons=(rodocp.Tendon(offset=0.02),)),))
s_straight = rodocp.solve_statics(straight, [2.0])
for sh, label in ((s_tapered, "tapered routing"), (s_straight, "straight routing")):
    plt.plot(sh.positions[:, 0], sh.positions[:, 2], label=label)
plt.axis("equal"); plt.legend();
# a straight tendon gives a constant-curvature arc; the tapered one bends less toward the tip
print("curvature at base / tip, tapered:", s_tapered.curvature[[0, -1], 1].round(4))
print("curvature at base / tip, straight:", s_straight.curvature[[0, -1], 1].round(4))
assert abs(s_tapered.curvature[-1, 1]) < abs(s_tapered.curvature[0, 1])''',
    md("## A short dynamic rollout\n\nBDF-α time stepping (dt = 10 ms) of the TOML robot "
       "after a tension step; the tip swings and, lightly damped, keeps oscillating."),
    '''sim = rodocp.Simulator(robot, dt=0.01)
sim.reset()
tip = [sim.step([1.0, 0.0, 0.0, 0.5, 0.0, 0.0]).tip_position for _ in range(40)]
tip = np.array(tip)
plt.plot(np.arange(1, 41) * 0.01, tip[:, 0]); plt.xlabel("t [s]"); plt.ylabel("tip x [m]");
print("static tip x:", shape.tip_position[0].round(4), " dynamic tip x after 0.4 s:", tip[-1, 0].round(4))''',
]

MPC = [
    md("# Koopman MPC shape control: from data to closed loop\n\nCollect ramp-and-hold "
       "trajectories of the 1-segment robot, fit a Δu Koopman model with the per-segment "
       "projection, and drive the simulated robot to a target shape with the linear MPC. "
       "(Small settings so the notebook runs in about a minute; the paper's data sets have "
       "480 trajectories.)"),
    '''import tempfile, pathlib
import rodocp
from rodocp.collect import CollectionSettings, collect
from rodocp.dataset import TrajectoryDataset
from rodocp.koopman import KoopmanModel, Lifting
from rodocp.control import LinearMPC, run_closed_loop, target_from_shape
from rodocp.viz.figures import plot_closed_loop
robot = rodocp.load_robot("tendon_1seg")
work = pathlib.Path(tempfile.mkdtemp())''',
    '''summary = collect(robot, work / "train.zarr", CollectionSettings(trajectories=30, steps=250, seed=0), workers=2, progress=False)
data = TrajectoryDataset(work / "train.zarr", robot)
print(summary.completed, "trajectories,", data.array("points").shape)''',
    '''lifting = Lifting(num_segments=1, points_per_segment=10, projection=True, delays=2, input="delta")
model = KoopmanModel.fit(data, lifting, alpha=0.0)
print("lifted dimension", lifting.lifted_dim, "| one-step validation MSE", f"{model.provenance['validation_mse']:.2e}",
      "| spectral radius", round(model.spectral_radius(), 4))''',
    md("## Closed loop\n\nThe simulator is the plant; the controller sees only the measured "
       "backbone points and segment frames. Q weights points near the base more "
       "(the paper's weighted Q); the horizon is 0.6 s with move blocking."),
    '''target = target_from_shape(rodocp.solve_statics(robot, [3.0, 0.5, 0.0]), 10)
mpc = LinearMPC(model, q="weighted")
result = run_closed_loop(robot, mpc, target, 150, rrd=work / "run.rrd")
print({k: round(v, 6) if isinstance(v, float) else v for k, v in result.summary().items()})
plot_closed_loop(result, work / "run.png", title="1-segment robot, Koopman MPC")
from IPython.display import Image; Image(str(work / "run.png"))''',
    md("Open the rollout in the Rerun viewer with `rerun run.rrd` in the folder `work` (a "
       "temporary folder: copy the file where you keep results)."),
    'print("rollout:", (work / "run.rrd").name, f"({(work / \'run.rrd\').stat().st_size // 1000} kB)")',
]

COMPARE = [
    md("# Koopman MPC vs nonlinear MPC on the rod physics\n\nThe Koopman linear MPC against "
       "two controllers that use the physics model: the nonlinear MPC, whose prediction is a "
       "coarse copy of the rod dynamics (here 5 spatial steps instead of 100, 0.02 s time "
       "steps, a 0.5 s horizon; IPOPT with a Gauss–Newton Hessian from exact sensitivities), "
       "and the quasi-static controller, which solves the inverse statics problem at every "
       "step and ignores the dynamics."),
    '''import matplotlib.pyplot as plt, tempfile, pathlib
import rodocp
from rodocp.collect import CollectionSettings, collect
from rodocp.dataset import TrajectoryDataset
from rodocp.koopman import KoopmanModel, Lifting
from rodocp.control import LinearMPC, NonlinearMPC, QuasiStaticController, run_closed_loop, target_from_shape
robot = rodocp.load_robot("tendon_1seg")
work = pathlib.Path(tempfile.mkdtemp())
collect(robot, work / "train.zarr", CollectionSettings(trajectories=30, steps=250, seed=0), workers=2, progress=False)
model = KoopmanModel.fit(TrajectoryDataset(work / "train.zarr", robot), Lifting(1, 10, True, 2, "delta"), alpha=0.0)''',
    '''target = target_from_shape(rodocp.solve_statics(robot, [3.0, 0.5, 0.0]), 10)
results = {}
for name, controller in (("Koopman MPC", LinearMPC(model, q="weighted")),
                         ("NMPC (5 nodes)", NonlinearMPC(robot, nodes_per_segment=5)),
                         ("quasi-static (IPOPT)", QuasiStaticController(robot))):
    results[name] = run_closed_loop(robot, controller, target, 100)
    s = results[name].summary()
    print(f"{name:22s} final MSE {s['final_mse']:.2e}  lowest {s['min_mse']:.2e}  solve median {s['solve_ms_median']:.2f} ms")
for name, r in results.items():
    plt.semilogy(r.mse, label=name)
plt.xlabel("time step"); plt.ylabel("shape MSE [m²]"); plt.legend();''',
    md("The NMPC knows the physics, so its error falls furthest, at a solve time of a "
       "few tenths of a second (it re-plans every 0.02 s: in between it holds the input). The "
       "quasi-static controller reaches the static solution's tensions quickly but ignores the "
       "dynamics, so the lightly damped rod keeps oscillating about the target. The Koopman "
       "MPC solves in a fraction of a millisecond; `studies/koopman_vs_nmpc.py` compares the "
       "three on 20 targets per robot."),
]

NOTEBOOKS = {"01_define_a_robot": ROBOT, "02_koopman_mpc": MPC, "03_koopman_vs_nmpc": COMPARE}


def execute(nb, workdir: Path, timeout: int = 900):
    """Run every cell of ``nb`` in a fresh kernel, in ``workdir``; returns ``nb`` with outputs."""
    from nbclient import NotebookClient

    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(workdir)}}).execute()
    return nb


if __name__ == "__main__":
    import argparse
    import tempfile

    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--no-execute", action="store_true", help="write the cells only")
    parser.add_argument("names", nargs="*", help="notebooks to write (default: all)")
    args = parser.parse_args()
    HERE.mkdir(exist_ok=True)
    for name in args.names or NOTEBOOKS:
        nb = notebook(NOTEBOOKS[name])
        if not args.no_execute:
            with tempfile.TemporaryDirectory() as tmp:
                execute(nb, Path(tmp))
        nbf.write(nb, HERE / f"{name}.ipynb")
        print("wrote", HERE / f"{name}.ipynb")
