"""``rodocp demo``: the whole pipeline on a small robot, with a self-contained report.

compile → collect a reduced ramp-and-hold data set → fit the projected Δu Koopman model (and
the non-projected one for comparison) → check its prediction accuracy on held-out
trajectories → drive the simulated robot to seeded random targets with the linear MPC → drive
it to the first target with the nonlinear MPC on the rod physics, for comparison → write
``report.md`` with figures, a results table and the Rerun ``.rrd`` rollouts.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from rodocp.cli.common import UserError, add_command, add_dynamics_option, add_progress_option


def add_parser(sub) -> None:
    """Register the ``demo`` sub-command."""
    p = add_command(sub, "demo", "the whole pipeline end to end, with a report", [
        "rodocp demo",
        "rodocp demo --model tendon_1seg --dynamics paper --out demo-paper --targets 5"])
    p.add_argument("--model", default="tendon_2seg", help="robot (default: tendon_2seg)")
    add_dynamics_option(p)
    p.add_argument("--out", default="rodocp-demo", help="report folder (default: rodocp-demo)")
    p.add_argument("--trajectories", type=int, default=60, help="training trajectories")
    p.add_argument("--targets", type=int, default=3, help="closed-loop targets")
    p.add_argument("--steps", type=int, default=200, help="closed-loop steps per target")
    p.add_argument("--workers", type=int, default=2, help="collection worker processes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--nmpc-nodes", type=int, default=5,
                   help="spatial steps per segment of the NMPC's prediction model (0: no NMPC "
                        "comparison)")
    p.add_argument("--nmpc", choices=("ipopt", "rti"), default="ipopt",
                   help="how the NMPC is solved: IPOPT (capped at 0.5 s per re-plan; default) "
                        "or the real-time iteration (one Gauss-Newton QP per re-plan, about 3x "
                        "faster)")
    add_progress_option(p)
    p.set_defaults(func=cmd_demo)


DEMO_REFRESH = 3
"""``--nmpc rti`` refreshes its sensitivities every 3 re-plans: on the demo's robot about as
accurate as the exact RTI at a quarter of its time per re-plan (``benchmarks/nmpc_setting.py``).
IPOPT stays the default: in that benchmark it was more accurate on the demo's target in one
run and less in another (its 0.5 s cap per re-plan makes it depend on the machine's load)."""
NMPC_SCHEMES = {"rti": f"real-time iteration: one Gauss–Newton QP per re-plan (OSQP), "
                       f"sensitivities refreshed every {DEMO_REFRESH} re-plans",
                "ipopt": "IPOPT, Gauss–Newton, capped at 0.5 s per re-plan"}


def _stage(text: str) -> float:
    print(f"\n== {text}", flush=True)
    return time.perf_counter()


def cmd_demo(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import rodocp
    from rodocp.collect import CollectionSettings, collect
    from rodocp.control import LinearMPC, random_target, run_closed_loop
    from rodocp.control.diagnosis import diagnose
    from rodocp.dataset import TrajectoryDataset
    from rodocp.koopman import KoopmanModel, Lifting
    from rodocp.koopman.evaluation import prediction_errors
    from rodocp.koopman.quality import KoopmanFitWarning
    from rodocp.viz.figures import plot_closed_loop

    if args.trajectories < 4 or args.targets < 1 or args.steps < 1 or args.nmpc_nodes < 0:
        raise UserError("--trajectories must be >= 4, --targets and --steps >= 1, "
                        "--nmpc-nodes >= 0")
    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    robot = rodocp.load_robot(args.model, dynamics=args.dynamics)
    timings: dict[str, float] = {}

    t0 = _stage(f"1/6 compile {robot.name} ({robot.num_segments} segments, "
                f"{robot.num_tendons} tendons, {robot.dynamics} dynamics; cached after the "
                "first run)")
    sim = rodocp.Simulator(robot, dt=0.01)
    rodocp.solve_statics(robot, np.zeros(robot.num_tendons))
    timings["compile"] = time.perf_counter() - t0
    print(f"   ready in {timings['compile']:.1f} s")

    t0 = _stage(f"2/6 collect {args.trajectories} training + {max(4, args.trajectories // 6)} "
                f"held-out ramp-and-hold trajectories (250 steps of 10 ms)")
    data = {}
    for name, n, seed in (("train", args.trajectories, args.seed),
                          ("test", max(4, args.trajectories // 6), args.seed + 1)):
        path = out / "data" / f"{name}.zarr"
        settings = CollectionSettings(trajectories=n, steps=250, seed=seed)
        resume = path.exists()
        try:
            collect(robot, path, settings, workers=args.workers, resume=resume,
                    progress=args.progress)
        except ValueError:  # an old store with other settings: start over
            import shutil

            shutil.rmtree(path)
            collect(robot, path, settings, workers=args.workers, progress=args.progress)
        data[name] = TrajectoryDataset(path, robot)
    timings["collect"] = time.perf_counter() - t0
    print(f"   collected in {timings['collect']:.1f} s")

    t0 = _stage("3/6 fit Koopman models (Δu input, 2 delays, least squares)")
    models, accuracy = {}, {}
    for projection in (True, False):
        lif = Lifting(robot.num_segments, 10, projection=projection, delays=2, input="delta")
        with warnings.catch_warnings(record=True) as caught:  # printed as notes below
            warnings.simplefilter("always", KoopmanFitWarning)
            model = KoopmanModel.fit(data["train"], lif, alpha=0.0)
        name = "projected" if projection else "not projected"
        models[name] = model
        model.save(out / f"koopman_{name.replace(' ', '_')}.npz")
        accuracy[name] = prediction_errors(model, data["test"], 150)[0].mean(axis=0)
        print(f"   {name:>13}: lifted dimension {lif.lifted_dim}, one-step validation MSE "
              f"{model.provenance.get('validation_mse', float('nan')):.2e}; open-loop MSE "
              f"at 10 / 50 steps {accuracy[name][9]:.2e} / {accuracy[name][49]:.2e} m²")
        for w in caught:
            print(f"   note ({name}): {w.message}")
    timings["fit"] = time.perf_counter() - t0

    t0 = _stage(f"4/6 linear MPC (projected model, Q = 20 I) to {args.targets} random targets, "
                f"{args.steps} steps each")
    mpc = LinearMPC(models["projected"], q="identity")
    runs, failures = [], {}
    for i in range(args.targets):
        target = random_target(robot, args.seed + i)
        rrd = out / f"target_{i}.rrd"
        res = run_closed_loop(robot, mpc, target, args.steps, simulator=sim, rrd=rrd,
                              progress=args.progress)
        plot_closed_loop(res, out / f"target_{i}.png",
                         title=f"{robot.name}, target seed {args.seed + i}")
        s = res.summary()
        diagnosis = diagnose(mpc, res)
        if diagnosis:
            failures[f"linear MPC, target {i}"] = diagnosis
        runs.append({"seed": args.seed + i, "target_tensions": target.tensions.tolist(), **s,
                     "diagnosis": diagnosis})
        print(f"   target {i}: MSE {s['initial_mse']:.2e} -> {s['final_mse']:.2e} m² "
              f"({s['reduction']:.3g}×, lowest {s['min_mse']:.2e}); solve median "
              f"{s['solve_ms_median']:.2f} ms; {s['real_time_factor']:.2f}× real time")
        runs[-1]["mse"] = res.mse.tolist()
    timings["control"] = time.perf_counter() - t0

    nmpc_run = None
    if args.nmpc_nodes:
        from rodocp.control import NonlinearMPC, RealTimeNMPC

        scheme = NMPC_SCHEMES[args.nmpc]
        t0 = _stage(f"5/6 nonlinear MPC on the rod physics ({args.nmpc_nodes} nodes per segment, "
                    f"0.02 s steps, 0.5 s horizon; {scheme}) to target seed {args.seed}")
        if args.nmpc == "rti":
            nmpc = RealTimeNMPC(robot, nodes_per_segment=args.nmpc_nodes, refresh=DEMO_REFRESH)
        else:  # IPOPT capped at 0.5 s per re-plan: the demo's time budget, not its best
            nmpc = NonlinearMPC(robot, nodes_per_segment=args.nmpc_nodes, max_seconds=0.5)
        target = random_target(robot, args.seed)
        res = run_closed_loop(robot, nmpc, target, args.steps, simulator=sim,
                              rrd=out / "nmpc_target_0.rrd", progress=args.progress)
        plot_closed_loop(res, out / "nmpc_target_0.png",
                         title=f"{robot.name}, NMPC ({args.nmpc}), target seed {args.seed}")
        s = res.summary()
        diagnosis = diagnose(nmpc, res)
        if diagnosis:
            failures["nonlinear MPC"] = diagnosis
        nmpc_run = {"seed": args.seed, "nodes_per_segment": args.nmpc_nodes,
                    "scheme": args.nmpc, "cut_short_solves": nmpc.cut_short,
                    **s, "diagnosis": diagnosis, "mse": res.mse.tolist()}
        split = (f" (preparation {s['preparation_ms_median']:.0f} + feedback "
                 f"{s['feedback_ms_median']:.1f} ms)" if "preparation_ms_median" in s else
                 f" ({len(res.solves)} solves, {nmpc_run['cut_short_solves']} cut short by "
                 "the caps)")
        if s["model_stalls"] or s["model_resets"]:
            split += (f"; prediction model reset {s['model_resets']} and stalled "
                      f"{s['model_stalls']} times")
        print(f"   NMPC: MSE {s['initial_mse']:.2e} -> {s['final_mse']:.2e} m² "
              f"({s['reduction']:.3g}×, lowest {s['min_mse']:.2e}), final RMS "
              f"{s['final_rms_mm']:.2f} mm; solve median {s['solve_ms_median']:.0f} ms{split}; "
              f"{s['real_time_factor']:.2f}× real time")
        timings["nmpc"] = time.perf_counter() - t0

    _stage("6/6 report")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for name, acc in accuracy.items():
        axes[0].semilogy(np.arange(1, acc.size + 1), acc, label=name)
    axes[0].set(xlabel="prediction horizon [steps]", ylabel="world-frame MSE [m²]",
                title="Koopman open-loop accuracy (held-out)")
    for r in runs:
        axes[1].semilogy(r["mse"], label=f"Koopman MPC, target seed {r['seed']}")
    if nmpc_run is not None:
        axes[1].semilogy(nmpc_run["mse"], "k--", label=f"NMPC, target seed {nmpc_run['seed']}")
    axes[1].set(xlabel="time step", ylabel="shape MSE [m²]", title="closed loop")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.savefig(out / "summary.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    timings["total"] = time.perf_counter() - t_start
    results = {"robot": robot.name, "dynamics": robot.dynamics,
               "trajectories": args.trajectories, "timings_s": timings,
               "accuracy_mse_at": {k: {h: float(v[h - 1]) for h in (1, 10, 50, 150)}
                                   for k, v in accuracy.items()},
               "closed_loop": [{k: v for k, v in r.items() if k != "mse"} for r in runs],
               "nmpc": None if nmpc_run is None else {k: v for k, v in nmpc_run.items()
                                                      if k != "mse"},
               "failed_stages": failures}
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "report.md").write_text(_report(results, runs))
    print(f"\nreport: {out / 'report.md'} (figures, table, results.json)")
    print(f"rollouts: open with `rerun {out / 'target_0.rrd'}` (one .rrd per target)")
    print(f"total {timings['total']:.0f} s")
    if failures:
        for stage, diagnosis in failures.items():
            print(f"FAILED: {stage}: {diagnosis}")
        return 1
    print("diagnosis: every closed loop controlled the robot")
    return 0


def _report(results: dict, runs: list[dict]) -> str:
    t = results["timings_s"]
    lines = [
        f"# rodocp demo: {results['robot']}",
        "",
        f"Pipeline in {t['total']:.0f} s: compile {t['compile']:.1f} s, collect "
        f"{t['collect']:.1f} s ({results['trajectories']} training trajectories), fit "
        f"{t['fit']:.1f} s, closed loop {t['control']:.1f} s"
        + (f", NMPC {t['nmpc']:.1f} s." if "nmpc" in t else "."),
        "",
        "![summary](summary.png)",
        "",
        "## Koopman prediction accuracy (world-frame MSE, m², held-out trajectories)",
        "",
        "| model | 1 step | 10 steps | 50 steps | 150 steps |",
        "|---|---|---|---|---|",
    ]
    for name, acc in results["accuracy_mse_at"].items():
        lines.append(f"| {name} | " + " | ".join(f"{acc[h]:.2e}" for h in (1, 10, 50, 150))
                     + " |")
    lines += ["", "## Linear MPC closed loop (projected Δu model, Q = 20 I)", "",
              "| target seed | initial MSE | final MSE | reduction | lowest MSE | solve median "
              "[ms] | solve p99 [ms] | real-time factor | rollout |",
              "|---|---|---|---|---|---|---|---|---|"]
    for i, r in enumerate(runs):
        lines.append(f"| {r['seed']} | {r['initial_mse']:.2e} | {r['final_mse']:.2e} | "
                     f"{r['reduction']:.3g}× | {r['min_mse']:.2e} | {r['solve_ms_median']:.2f} | "
                     f"{r['solve_ms_p99']:.2f} | {r['real_time_factor']:.2f} | "
                     f"[target_{i}.rrd](target_{i}.rrd) |")
    lines += [""] + [f"![target {i}](target_{i}.png)" for i in range(len(runs))]
    n = results["nmpc"]
    if n is not None:
        koop = runs[0]
        lines += ["", f"## Koopman MPC vs nonlinear MPC (target seed {n['seed']})", "",
                  "The NMPC predicts with the rod dynamics themselves (a copy of the robot with "
                  f"{n['nodes_per_segment']} spatial steps per segment, 0.02 s steps, 0.5 s "
                  f"horizon; {NMPC_SCHEMES[n.get('scheme', 'ipopt')]}) and re-plans every "
                  "0.02 s.", "",
                  "| controller | final MSE | reduction | lowest MSE | solve median [ms] | "
                  "solve p99 [ms] | real-time factor | rollout |",
                  "|---|---|---|---|---|---|---|---|",
                  f"| Koopman MPC | {koop['final_mse']:.2e} | {koop['reduction']:.3g}× | "
                  f"{koop['min_mse']:.2e} | {koop['solve_ms_median']:.2f} | "
                  f"{koop['solve_ms_p99']:.2f} | {koop['real_time_factor']:.2f} | "
                  "[target_0.rrd](target_0.rrd) |",
                  f"| NMPC | {n['final_mse']:.2e} | {n['reduction']:.3g}× | {n['min_mse']:.2e} | "
                  f"{n['solve_ms_median']:.0f} | {n['solve_ms_p99']:.0f} | "
                  f"{n['real_time_factor']:.2f} | [nmpc_target_0.rrd](nmpc_target_0.rrd) |",
                  "", "![NMPC](nmpc_target_0.png)"]
    lines += ["", "Open a rollout in the Rerun viewer: `rerun target_0.rrd`.", ""]
    return "\n".join(lines)
