"""The report of a comparison: ``report.md`` and its figure, made from ``results.json``.

The table gives, per controller, the final RMS shape error in mm (median and p90 over the
targets), the median steps until the error stays within 2 mm, the compute per re-plan, and the
failed runs, stalled prediction models and capped solves. The figure shows the RMS error over
time (median over the targets, with the 10–90 % band) of every controller.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rodocp.compare.controllers import short_name
from rodocp.compare.summary import padded_curves
from rodocp.compare.world import DT
from rodocp.control.closed_loop import FINAL_WINDOW, SETTLE_MM

__all__ = ["write_report", "table_rows", "TABLE_HEADER", "FIGURE", "plot_error_over_time"]

TABLE_HEADER = ("controller", "final RMS [mm], median (p90)", "settle [steps]",
                "compute / re-plan [ms]", "failed", "stalled", "capped")
"""Columns of the report's table (:func:`table_rows`)."""
FIGURE = "error_over_time.png"
"""File name of the report's figure."""


def _mm(x: float | None) -> str:
    return "failed" if x is None else f"{x:.3g}"


def table_rows(results: dict) -> list[tuple[str, ...]]:
    """The report table's rows (one per controller, in the settings' order) from a
    ``results.json``."""
    rows = []
    for name in results["settings"]["controllers"]:
        row = results["table"].get(name)
        fail = results["failures"].get(name, {"failed": 0, "runs": 0})
        if row is None:
            continue
        marks = (" (data-driven)" if row["data_driven"] else "") + (" (oracle)" if row["oracle"]
                                                                     else "")
        settle = ("—" if row["settle_steps_median"] is None
                  else f"{row['settle_steps_median']:.0f}")
        if row["final_rms_mm_median"] is None:  # most runs failed: it did not control it
            marks += " ✗"
        rows.append((
            f"{short_name(name)}{marks}",
            f"{_mm(row['final_rms_mm_median'])} ({_mm(row['final_rms_mm_p90'])})",
            settle,
            "—" if row["solve_ms_median"] is None else f"{row['solve_ms_median']:.3g}",
            f"{fail['failed']} / {fail['runs']}",
            "—" if row["model_stalls"] is None else str(row["model_stalls"]),
            "—" if row["cut_short_solves"] is None else str(row["cut_short_solves"])))
    return rows


def plot_error_over_time(runs: list[dict], names: list[str], path: Path, title: str) -> Path:
    """Median RMS error over time per controller, with its 10–90 % band over the targets.

    Every run of a controller counts, as in the table: a run that stopped early is the worst
    after its last step (its curve is padded with inf; a median or band above every finite
    value is not drawn there).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.2))
    for name in names:
        curves = padded_curves([r for r in runs if r["controller"] == name])
        if not curves.size:
            continue
        t = np.arange(curves.shape[1]) * DT

        def finite(x):
            return np.where(np.isfinite(x), x, np.nan)

        (line,) = ax.semilogy(t, finite(np.median(curves, axis=0)), label=short_name(name))
        if len(curves) > 1:
            ax.fill_between(t, finite(np.percentile(curves, 10, axis=0)),
                            finite(np.percentile(curves, 90, axis=0)), color=line.get_color(),
                            alpha=0.15, linewidth=0)
    ax.axhline(SETTLE_MM, color="0.5", linestyle=":", linewidth=1)
    ax.set(xlabel="time [s]", ylabel="RMS shape error [mm]", title=title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=2)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _modes_lines(modes: dict | None) -> list[str]:
    """The robot's first natural periods, and a warning when the window is shorter than the
    first."""
    if not modes or "error" in modes:
        return []
    lines = [f"First natural periods of the nominal robot at the straight shape (its "
             f"{modes['nodes_per_segment']}-node/segment model, impulse responses): "
             f"{modes['description']}.", ""]
    if modes["window_shorter_than_first_period"]:
        lines += [f"**Warning:** the {modes['window_s']:g} s window is shorter than the first "
                  f"period ({modes['first_period_s']:.3g} s): every controller is judged "
                  f"before the rod has swung once.", ""]
    return lines


def write_report(results: dict, runs: list[dict], out: Path) -> Path:
    """Write ``report.md`` and its figure (:data:`~rodocp.compare.report.FIGURE`) into
    ``out``."""
    s = results["settings"]
    sc = results["scenario"]
    one_robot = sc["mismatch"] == 0 and sc["payload_g"] == 0
    robots = ("the nominal robot" if one_robot
              else f"{len(sc['true_robot_seeds'])} true robots")
    title = f"{results['robot']}, {sc['name']} scenario, {robots}, {s['targets']} targets"
    plot_error_over_time(runs, s["controllers"], out / FIGURE, title)
    where = ("on the nominal robot itself" if one_robot
             else f"on true robots {sc['true_robot_seeds']} (the nominal robot with seeded "
                  f"parameter errors ×{sc['mismatch']:g}, payload {sc['payload_g']:g} g)")
    lines = [f"# rodocp compare: {results['robot']}", "",
             f"`{results['command']}`" if results.get("command") else "", "",
             f"{results['dynamics']} dynamics; scenario **{sc['name']}** (sensor noise "
             f"{sc['noise_mm']:g} mm); {s['targets']} seeded targets of {s['steps']} steps "
             f"({s['steps'] * DT:g} s), {where}; commit "
             f"{results['commit']}" + ("" if results["commits"] == [results["commit"]] else
                                       f" (its runs: {', '.join(results['commits'])})")
             + f"; {results['wall_seconds']:.0f} s.", "",
             f"Final RMS: the mean over the last {FINAL_WINDOW} steps, median (p90) over the "
             f"targets, a failed run counted as the worst ('failed': the median or p90 is a "
             f"failed run; ✗: the controller did not control the robot). Settle: steps until "
             f"the error stays within {SETTLE_MM:g} mm (median; — if most runs never do). "
             f"Failed: runs stopped by an error, diagnosed as not controlling the robot, or "
             f"ending farther from the target than the open loop on the same target. "
             f"Stalled: re-plans at which the NMPC's prediction model held its last state. "
             f"Capped: solves cut short by an iteration or time cap (—: the controller does "
             f"not count it). The error floor is the sensor noise, "
             f"{results['floor_rms_mm']:g} mm.", "",
             *_modes_lines(results.get("modes")),
             "| " + " | ".join(TABLE_HEADER) + " |",
             "|" + "---|" * len(TABLE_HEADER)]
    lines += ["| " + " | ".join(row) + " |" for row in table_rows(results)]
    lines += ["", f"![RMS error over time]({FIGURE})", ""]
    reference = next((row["reference"] for row in results["table"].values()
                      if "reference" in row), None)
    if reference is not None:
        ref_row = results["table"][reference]
        lines += [f"## Against the optimum ({short_name(reference)})", "",
                  "Each controller's final RMS over the optimum's on the same target, median "
                  "over the targets (a failed run counted as the worst):", ""]
        for n in s["controllers"]:
            row = results["table"].get(n)
            if row is None or n == reference:
                continue
            ratio = row["ratio_to_optimum_median"]
            lines.append(f"- {short_name(n)}: "
                         + ("failed" if ratio is None else f"{ratio:.3g}×")
                         + f" ({row['ratio_to_optimum_targets']} targets)")
        if ref_row.get("plans_not_converged"):
            lines.append(f"- the optimum's solve did not converge on "
                         f"{ref_row['plans_not_converged']} of {ref_row['runs']} targets "
                         f"(cut short: its plan is not the optimum there)")
        lines.append("")
    described = results.get("protocol", {}).get("controllers", {})
    lines += ["## What each controller is", ""]
    lines += [f"- **{short_name(n)}** ({n}): {described[n]['description']}"
              for n in s["controllers"] if n in described]
    lines.append("")
    if results["failing_controllers"]:
        lines += ["## Controllers that failed on every target", ""]
        lines += [f"- **{short_name(n)}**: {d}" for n, d in
                  results["failing_controllers"].items()]
        lines.append("")
    partial = {n: f for n, f in results["failures"].items()
               if 0 < f["failed"] < f["runs"]}
    if partial:
        lines += ["## Failed runs (each counted as its controller's worst)", ""]
        for n, f in partial.items():
            lines += [f"- {short_name(n)}, target {seed}: {why}"
                      for seed, why in zip(f["failed_seeds"], f["diagnoses"], strict=True)]
        lines.append("")
    if results["models"]:
        lines += ["## Models" + ("" if one_robot else " (one per true robot)"), ""]
        for label, m in results["models"].items():
            if "error" in m:  # its controllers' runs failed
                lines.append(f"- {label}: could not be made: {m['error']}")
                continue
            if "held_out_open_loop" in m:  # a learned strain model
                lines.append(f"- {label}: {m['description']}; spectral radius "
                             f"{m['spectral_radius']:.4f}")
                continue
            v = m["in_sample_open_loop"]
            lines.append(f"- {label}: {m['description']}; spectral radius "
                         f"{m['spectral_radius']:.4f}; {m['snapshots']} snapshots for "
                         f"{m['regressors']} regressors; open loop {v['horizon']} steps ahead "
                         f"{1e3 * v['rmse_m']:.3g} mm RMS against "
                         f"{1e3 * v['persistence_rmse_m']:.3g} mm for holding the last shape "
                         f"(in sample)")
            lines += [f"  - warning: {text}" for text in m["warnings"]]
        lines.append("")
    if results["rollouts"]:
        lines += ["## Rollouts of the first target (open with `rerun FILE`)", ""]
        lines += [f"- {name}: [{path}]({path})" for name, path in results["rollouts"].items()]
        lines.append("")
    lines += ["Every number above is in `results.json`; every run in `runs.jsonl`.", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
