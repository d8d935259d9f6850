"""A comparison's table: one row per robot and controller, from the runs' records.

The figures are the final RMS shape error in mm (mean over the last 20 steps), the steps until
it stays within 2 mm, the compute per re-plan, the runs an error stopped and the controllers'
rescues (capped solves, model resets and stalls); reductions are capped at the floor
(:func:`~rodocp.compare.world.floor_mse`).
"""

from __future__ import annotations

import numpy as np

from rodocp.compare.controllers import CONTROLLERS
from rodocp.compare.runs import run_key
from rodocp.compare.world import floor_mse

__all__ = ["counter_totals", "summarize_runs", "summarize"]

NOT_RECORDED = "before #35 (not recorded)"


def counter_totals(runs: list[dict]) -> dict:
    """The controllers' rescues summed over ``runs`` (failed ones too).

    ``cut_short_solves``, ``model_resets``, ``model_stalls``
    (:data:`rodocp.control.closed_loop.COUNTERS`): None where a run did not record the counter
    (runs logged before every run recorded all three), never a silent 0; and ``commits``, the
    commits that made the runs.
    """
    from rodocp.control.closed_loop import COUNTERS

    totals = {}
    for name in COUNTERS:
        key = "cut_short_solves" if name == "cut_short" else name
        totals[key] = (int(sum(r[name] for r in runs)) if all(name in r for r in runs)
                       else None)
    totals["commits"] = sorted({r.get("commit", NOT_RECORDED) for r in runs})
    return totals


def summarize_runs(rs: list[dict], noise_mm: float) -> dict:
    """One table row from the runs of one controller on one robot.

    Median and p90 over targets of the final RMS error (mm), the median steps to stay within
    2 mm (None if most runs never do), the compute per re-plan, the failed runs (stopped by an
    error; their errors are left out of the RMS figures) and :func:`counter_totals`.
    """
    failed = [r for r in rs if r["error"]]
    ok = [r for r in rs if not r["error"]]
    if not ok:  # every run failed: nothing to measure
        return {"runs": len(rs), "failed_runs": len(failed), "seeds": [r["seed"] for r in rs],
                "final_rms_mm_median": None, "final_rms_mm_p90": None,
                "settle_steps_median": None, "settled_fraction": 0.0,
                "median_reduction_capped": None, "solve_ms_median": None,
                "solve_ms_p99": None, "failed_solves": 0, **counter_totals(rs),
                "final_rms_mm": [], "rms_mm_median": [],
                "errors": sorted({r["error"] for r in failed})}
    final = np.array([r["final_rms_mm"] for r in ok])
    settle = np.array([np.inf if r["settle_steps"] is None else r["settle_steps"] for r in ok])
    settle_median = float(np.median(settle))
    solves = np.concatenate([r["solves_seconds"] for r in rs]) * 1e3
    floor = floor_mse(noise_mm)
    reductions = [r["initial_mse"] / max(r["final_mse"], floor) for r in ok]
    rms = np.array([r["rms_mm"] for r in ok if len(r["rms_mm"]) == len(ok[0]["rms_mm"])])
    phases = {}  # the real-time iterations' two phases, when every run recorded them
    if all(r.get("preparation_ms_p99") is not None for r in ok):
        phases = {"preparation_ms_p99_worst": float(max(r["preparation_ms_p99"] for r in ok)),
                  "feedback_ms_median": float(np.median([r["feedback_ms_median"] for r in ok])),
                  "feedback_ms_p99_worst": float(max(r["feedback_ms_p99"] for r in ok))}
    if all("closed_loop_prediction_rms_mm" in r for r in ok):
        ahead = ok[0]["closed_loop_prediction_rms_mm"]
        phases["closed_loop_prediction_rms_mm"] = {
            k: float(np.median([r["closed_loop_prediction_rms_mm"][k] for r in ok]))
            for k in ahead}
    return {
        "runs": len(rs), "failed_runs": len(failed), "seeds": [r["seed"] for r in rs],
        "final_rms_mm_median": float(np.median(final)),
        "final_rms_mm_p90": float(np.percentile(final, 90)),
        "settle_steps_median": None if not np.isfinite(settle_median) else settle_median,
        "settled_fraction": float(np.mean(np.isfinite(settle))),
        "median_reduction_capped": float(np.median(reductions)),
        "solve_ms_median": float(np.median(solves)),
        "solve_ms_p99": float(np.percentile(solves, 99)),
        "failed_solves": int(sum(r["failed_solves"] for r in rs)),
        **counter_totals(rs), **phases,
        "final_rms_mm": final.tolist(),
        "rms_mm_median": np.median(rms, axis=0).round(4).tolist() if rms.size else [],
    }


def summarize(runs: list[dict], noise_mm: float) -> dict:
    """Per robot and controller, the row of :func:`summarize_runs`, with ``data_driven`` and
    ``oracle`` from :data:`~rodocp.compare.controllers.CONTROLLERS`."""
    table: dict = {}
    for robot in sorted({run_key(r)[0] for r in runs}):
        rows = table.setdefault(robot, {})
        for name, spec in CONTROLLERS.items():
            rs = sorted((r for r in runs if run_key(r)[:2] == (robot, name)),
                        key=lambda r: r["seed"])
            if rs:
                rows[name] = {"data_driven": spec.data_driven, "oracle": spec.oracle,
                              **summarize_runs(rs, noise_mm)}
    return table
