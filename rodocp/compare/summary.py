"""A comparison's table: one row per robot and controller, from the runs' records.

This module is the only place where runs become table rows: ``rodocp compare`` and every study
call it. The figures are the final RMS shape error in mm (mean over the last 20 steps), the
steps until it stays within 2 mm, the compute per re-plan, the failed runs with their reasons
and the controllers' rescues (capped solves, model resets, stalls, strain refits); reductions
are capped at the floor (:func:`~rodocp.compare.world.floor_mse`).

**A failed run counts.** A run failed when it stopped with an error (its controller's
construction and its model's fit included), when it was diagnosed as not controlling the robot
(:func:`rodocp.control.diagnosis.diagnose`), or when a feedback controller ended farther from
the target than the open loop did on the same target (where the open loop ran; the
feed-forward baselines, :data:`FEEDFORWARD`, are not judged so). A failed run
stays in the median and the p90 as the worst outcome: it ranks above every run that did not
fail, and a median or p90 that falls on a failed run is None ("failed" in the tables).
"""

from __future__ import annotations

import numpy as np

from rodocp.compare.controllers import (
    CONTROLLERS,
    OPEN_LOOP,
    OPTIMUM,
    OPTIMUM_ORACLE,
    ORACLE,
    QUASI_STATIC,
)
from rodocp.compare.runs import run_key
from rodocp.compare.world import floor_mse

__all__ = ["FEEDFORWARD", "REFERENCES", "counter_totals", "failure_reason", "failed", "ranked",
           "padded_curves", "ratios_to_reference", "rejudge", "summarize_runs", "summarize"]

NOT_RECORDED = "not recorded"
FEEDFORWARD = (OPEN_LOOP, ORACLE, OPTIMUM, OPTIMUM_ORACLE, QUASI_STATIC)
"""Controllers that play tensions without feedback (the baselines, the reference, and the
quasi-static controller, whose inverse statics never read the measurement and so converge to
the open loop's tensions): not judged against the open loop."""
REFERENCES = (OPTIMUM_ORACLE, OPTIMUM)
"""The reference of every row's ratio, the first of these that ran (:func:`summarize`)."""


def failure_reason(run: dict, open_loop_mm: float | None = None) -> str | None:
    """Why ``run`` failed, or None.

    Parameters
    ----------
    run
        A run's record (:func:`rodocp.compare.runs.run_target`).
    open_loop_mm
        The open loop's final RMS on the same target (mm), when it ran: a feedback controller
        that ends above it did not control the robot.
    """
    if run.get("error"):
        return run.get("diagnosis") or run["error"]
    if run.get("diagnosis"):
        return run["diagnosis"]
    final = run.get("final_rms_mm")
    if (open_loop_mm is not None and final is not None and run["controller"] not in FEEDFORWARD
            and final > open_loop_mm):
        return (f"ended at {final:.3g} mm, farther than the open loop's {open_loop_mm:.3g} mm "
                f"on the same target: the controller did not control the robot")
    return None


def failed(runs: list[dict], open_loop_mm: dict[int, float] | None = None) -> np.ndarray:
    """Per run, whether it failed (:func:`failure_reason`)."""
    open_loop_mm = open_loop_mm or {}
    return np.array([failure_reason(r, open_loop_mm.get(r["seed"])) is not None for r in runs],
                    dtype=bool)


def ranked(values, failures: np.ndarray, q: float = 50.0, *, higher_is_worse: bool = True
           ) -> float | None:
    """The ``q``-th percentile of per-run ``values`` with every failed run ranked as the worst
    outcome (above every other where higher is worse, below every other for a reduction);
    None when it falls on a failed run, or when there are no runs.

    Every table's medians and percentiles count failed runs this way.
    """
    x = np.array([np.nan if bad or v is None else v for v, bad in zip(values, failures,
                                                                      strict=True)], float)
    if x.size == 0:
        return None
    # rank: best first, failed runs (NaN, which sorts last either way) at the end
    order = np.sort(x) if higher_is_worse else -np.sort(-x)
    h = (x.size - 1) * q / 100.0  # the linear interpolation of numpy's default percentile
    lo, hi = int(np.floor(h)), int(np.ceil(h))
    if not (np.isfinite(order[lo]) and np.isfinite(order[hi])):
        return None
    return float(order[lo] + (h - lo) * (order[hi] - order[lo]))


def counter_totals(runs: list[dict]) -> dict:
    """The controllers' rescues summed over ``runs`` (failed ones too).

    ``cut_short_solves``, ``model_resets``, ``model_stalls``, ``refits``
    (:data:`rodocp.control.closed_loop.COUNTERS`): the sum over the runs that counted; None
    when no run counted (a controller that does not keep the counter, or runs logged before
    it was recorded), never a silent 0. A run that stopped before its controller ran counts
    nothing and does not make the total None. ``commits``: the commits that made the runs.
    """
    from rodocp.control.closed_loop import COUNTERS

    totals = {}
    ran = [r for r in runs if r.get("replans") is not None or "replans" not in r]
    for name in COUNTERS:
        key = "cut_short_solves" if name == "cut_short" else name
        values = [r.get(name) for r in ran]
        totals[key] = (None if not values or any(v is None for v in values)
                       else int(sum(values)))
    # None above says "not counted" when the runs recorded the counters, else "not recorded"
    totals["counters_recorded"] = all(all(n in r for n in COUNTERS) for r in ran)
    totals["commits"] = sorted({r.get("commit", NOT_RECORDED) for r in runs})
    return totals


def summarize_runs(rs: list[dict], noise_mm: float,
                   open_loop_mm: dict[int, float] | None = None) -> dict:
    """One table row from the runs of one controller on one robot.

    Parameters
    ----------
    rs
        The runs, in any order.
    noise_mm
        The sensor noise σ (the floor of the reductions).
    open_loop_mm
        The open loop's final RMS by target seed, where it ran (:func:`failure_reason`).

    Returns
    -------
    dict
        ``runs``, ``failed_runs`` and ``failures`` (seed and reason of each failed run), the
        median and p90 over targets of the final RMS (mm, a failed run ranked worst; None when
        it falls on a failed run), the median steps to stay within 2 mm, the median reduction
        (a failed run's the lowest), the compute per re-plan, :func:`counter_totals`, and per seed
        ``final_rms_mm`` (None where the run stopped) and the median RMS per step
        (``rms_mm_median``: a run that stopped early counts as worst after its stop, None
        where the median is such a run).
    """
    rs = sorted(rs, key=lambda r: r["seed"])
    open_loop_mm = open_loop_mm or {}
    reasons = [failure_reason(r, open_loop_mm.get(r["seed"])) for r in rs]
    bad = np.array([r is not None for r in reasons], dtype=bool)
    finished = [r for r in rs if r.get("final_rms_mm") is not None]
    final = [r.get("final_rms_mm") for r in rs]
    settle = np.array([np.inf if b or r.get("settle_steps") is None else r["settle_steps"]
                       for r, b in zip(rs, bad, strict=True)])
    floor = floor_mse(noise_mm)
    reductions = [None if r.get("final_mse") is None
                  else r["initial_mse"] / max(r["final_mse"], floor) for r in rs]
    solves = np.concatenate([np.asarray(r["solves_seconds"], float) for r in rs]) * 1e3
    settle_median = float(np.median(settle))
    row = {
        "runs": len(rs), "failed_runs": int(bad.sum()),
        "failures": [{"seed": r["seed"], "reason": why}
                     for r, why in zip(rs, reasons, strict=True) if why],
        "seeds": [r["seed"] for r in rs],
        "final_rms_mm_median": ranked(final, bad, 50),
        "final_rms_mm_p90": ranked(final, bad, 90),
        "settle_steps_median": settle_median if np.isfinite(settle_median) else None,
        "settled_fraction": float(np.mean(np.isfinite(settle))),
        "median_reduction_capped": ranked(reductions, bad, 50, higher_is_worse=False),
        "solve_ms_median": float(np.median(solves)) if solves.size else None,
        "solve_ms_p99": float(np.percentile(solves, 99)) if solves.size else None,
        "failed_solves": int(sum(r.get("failed_solves") or 0 for r in rs)),
        **counter_totals(rs), **_phases(finished),
        "final_rms_mm": [r.get("final_rms_mm") for r in rs],
        "rms_mm_median": _median_curve(rs),
        "errors": sorted({why for why in reasons if why}),
    }
    return row


def _phases(ok: list[dict]) -> dict:
    """The real-time iterations' two phases and the learned model's closed-loop prediction
    errors, when every finished run recorded them."""
    phases = {}
    if ok and all(r.get("preparation_ms_p99") is not None for r in ok):
        phases = {"preparation_ms_p99_worst": float(max(r["preparation_ms_p99"] for r in ok)),
                  "feedback_ms_median": float(np.median([r["feedback_ms_median"] for r in ok])),
                  "feedback_ms_p99_worst": float(max(r["feedback_ms_p99"] for r in ok))}
    if ok and all("closed_loop_prediction_rms_mm" in r for r in ok):
        ahead = ok[0]["closed_loop_prediction_rms_mm"]
        phases["closed_loop_prediction_rms_mm"] = {
            k: float(np.median([r["closed_loop_prediction_rms_mm"][k] for r in ok]))
            for k in ahead}
    return phases


def padded_curves(rs: list[dict]) -> np.ndarray:
    """The runs' RMS error per step, (runs, steps of the longest): a run shorter than the
    longest (stopped early) is the worst (inf) after its last step. The table's median curve
    and the report's figure are made from the same array."""
    length = max((len(r.get("rms_mm") or []) for r in rs), default=0)
    curves = np.full((len(rs), length), np.inf)
    for i, r in enumerate(rs):
        rms = np.asarray(r.get("rms_mm") or [], float)
        curves[i, :rms.size] = rms
    return curves


def _median_curve(rs: list[dict]) -> list[float | None]:
    """Median RMS over the runs at every step (:func:`padded_curves`); None where the median
    is a stopped run's."""
    curves = padded_curves(rs)
    if not curves.shape[1]:
        return []
    med = np.median(curves, axis=0)
    return [round(float(x), 4) if np.isfinite(x) else None for x in med]


def rejudge(row: dict, open_loop: dict, name: str) -> dict:
    """A row summarized before failed runs counted (it has no ``failures``; every run finished)
    judged by :func:`failure_reason` against the open loop's row of the same world and targets
    (from another results file): the row with its median, p90 and failures recomputed. A row
    that already counts its failures, or whose runs do not all match the open loop's
    targets, is returned as it is."""
    if "failures" in row or row.get("failed_runs") or len(row["final_rms_mm"]) != row["runs"]:
        return row
    ol = dict(zip(open_loop["seeds"], open_loop["final_rms_mm"], strict=True))
    if not set(row["seeds"]) <= set(ol):
        return row
    runs = [{"seed": s, "controller": name, "final_rms_mm": x}
            for s, x in zip(row["seeds"], row["final_rms_mm"], strict=True)]
    reasons = [failure_reason(r, ol[r["seed"]]) for r in runs]
    bad = np.array([why is not None for why in reasons], dtype=bool)
    return {**row, "failed_runs": int(bad.sum()),
            "failures": [{"seed": r["seed"], "reason": why}
                         for r, why in zip(runs, reasons, strict=True) if why],
            "final_rms_mm_median": ranked(row["final_rms_mm"], bad, 50),
            "final_rms_mm_p90": ranked(row["final_rms_mm"], bad, 90),
            # the row has no per-run reductions to rank: unknown once a run failed
            "median_reduction_capped": (row.get("median_reduction_capped") if not bad.any()
                                        else None),
            "rejudged_against": "the open loop of another results file, same targets"}


def ratios_to_reference(row: dict, reference: dict) -> dict:
    """A row's final RMS as a ratio to the reference's (the optimum) on the same targets:
    the median of the per-target ratios (a failed run ranked worst), and on how many targets.
    Targets where the reference failed are left out."""
    ref = {s: x for s, x, in zip(reference["seeds"], reference["final_rms_mm"], strict=True)}
    bad_ref = {f["seed"] for f in reference["failures"]}
    failed_seeds = {f["seed"] for f in row["failures"]}
    pairs = [(s, x) for s, x in zip(row["seeds"], row["final_rms_mm"], strict=True)
             if s in ref and s not in bad_ref and ref[s] is not None]
    ratios = [None if x is None else x / max(ref[s], 1e-300) for s, x in pairs]
    bad = np.array([s in failed_seeds for s, _ in pairs], dtype=bool)
    return {"ratio_to_optimum_median": ranked(ratios, bad), "ratio_to_optimum_targets":
            len(pairs)}


def summarize(runs: list[dict], noise_mm: float) -> dict:
    """Per robot and controller, the row of :func:`summarize_runs`, with ``data_driven`` and
    ``oracle`` from :data:`~rodocp.compare.controllers.CONTROLLERS`; each robot's open-loop
    runs judge its feedback controllers' (:func:`failure_reason`), and where an optimum ran
    (:data:`REFERENCES`) every row gets its ratio to it (:func:`ratios_to_reference`)."""
    table: dict = {}
    for robot in sorted({run_key(r)[0] for r in runs}):
        rows = table.setdefault(robot, {})
        mine = [r for r in runs if run_key(r)[0] == robot]
        open_loop = {r["seed"]: r["final_rms_mm"] for r in mine
                     if r["controller"] == OPEN_LOOP and r.get("final_rms_mm") is not None
                     and not r.get("error")}
        for name, spec in CONTROLLERS.items():
            rs = [r for r in mine if r["controller"] == name]
            if rs:
                rows[name] = {"data_driven": spec.data_driven, "oracle": spec.oracle,
                              **summarize_runs(rs, noise_mm, open_loop)}
                if name in REFERENCES:
                    rows[name]["plans_not_converged"] = sum(
                        1 for r in rs if r.get("plan_converged") is False)
        reference = next((n for n in REFERENCES if n in rows), None)
        if reference is not None:
            for row in rows.values():
                row.update(reference=reference, **ratios_to_reference(row, rows[reference]))
    return table
