"""The generated tables of the documentation: the studies (docs/reproducing.md) and the
benchmarks (docs/performance.md).

Every number comes from a committed results file: ``studies/results[/paper_dynamics]/*.json``
(their ``commands`` and ``run_times``) and ``benchmarks/results/*.json``.
``tests/test_docs.py`` fails when a page's block differs from what this script generates.

    python tools/docs_tables.py            # print the blocks
    python tools/docs_tables.py --write    # replace them in the pages
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from results_table import RESULTS, ROOT, fmt

BENCHMARKS = ROOT / "benchmarks" / "results"

#: study → (what it reproduces, the command, its outputs)
STUDIES = {
    "koopman_accuracy": ("Fig. koopman-accuracy: world-frame prediction MSE against the horizon "
                         "for u / Δu × projected / not", "python studies/koopman_accuracy.py "
                         "--data DATA --segments N [--lasso]` (N = 1 … 5), then `python "
                         "studies/koopman_accuracy.py --data DATA --table",
                         "koopman_accuracy_tendon_<N>seg.json/.png, koopman_accuracy_table.json"),
    "steady_state_error": ("Fig. steady_err: drift of each model from an equilibrium",
                           "python studies/steady_state_error.py --data DATA --segments 3",
                           "steady_state_error_tendon_3seg.json/.png"),
    "shape_control": ("Fig. convergence and the results table: 200 targets × 200 steps × 5 robots",
                      "python studies/shape_control.py --data DATA --targets 200",
                      "shape_control.json/.png"),
    "sample_trajectories": ("Fig. s5results: three closed loops on 3–5 segments",
                            "python studies/sample_trajectories.py --data DATA",
                            "sample_trajectories.json/.png, .rrd rollouts in DATA/rrd"),
    "offset_free": ("beyond the paper: its named limitation, the steady-state error",
                    "python studies/offset_free.py --data DATA --targets 200",
                    "offset_free.json/.png"),
    "letters": ("the title figure: letters R and S on 4 segments",
                "python studies/letters.py --data DATA", "letters.json/.png, .rrd rollouts"),
    "koopman_vs_nmpc": ("beyond the paper: Koopman MPC against NMPC on the rod model",
                        "python studies/koopman_vs_nmpc.py --data DATA --targets 20",
                        "koopman_vs_nmpc.json/.png"),
    "mpc_tuning": ("R and horizon per robot, on tuning seeds 1000+",
                   "python studies/mpc_tuning.py --data DATA", "mpc_tuning.json/.png"),
    "nmpc_terminal": ("beyond the paper: the NMPC's terminal cost, horizon, QPs per re-plan and "
                      "state estimate, on tuning targets",
                      "python studies/nmpc_terminal.py --data DATA --segments 1,2,3 --targets 6",
                      "nmpc_terminal.json/.png"),
    "data_size": ("does more training data help the multi-segment Koopman MPC?",
                  "python studies/data_size.py --data DATA --dataset exp/2seg_x4.zarr "
                  "--segments 2 --sizes 480,960,1920", "data_size.json/.png"),
    **{f"control_quality_{scenario}": (
        f"beyond the paper: every controller in the {scenario} scenario, final RMS in mm",
        f"python studies/control_quality.py --data DATA --scenario {scenario}"
        + (" --targets 50" if scenario == "realistic" else " --segments 3 --targets 50"),
        f"control_quality_{scenario}.json/.png")
       for scenario in ("realistic", "ideal", "noisy", "mismatch")},
}
NOT_RECORDED = "not recorded"
NO_CLOSED_LOOPS = "— (model fits and open-loop predictions only)"


def _begin(name: str) -> str:
    return f"<!-- generated: {name} (tools/docs_tables.py); do not edit by hand -->"


END = "<!-- generated: end -->"


def run_time(dynamics: str, study: str) -> str:
    """The recorded wall time of a study's closed-loop runs (``run_times``)."""
    path = RESULTS[dynamics] / f"{study}.json"
    if not path.is_file():
        return NO_CLOSED_LOOPS if any(RESULTS[dynamics].glob(f"{study}_*.json")) else "not run"
    results = json.loads(path.read_text())
    if "run_seconds_in_log" in results:  # every run of the log, by its own wall time
        return (f"{fmt(results['run_seconds_in_log'] / 60)} min of runs for "
                f"{results['runs_in_log']} runs (sum of per-run wall times)")
    times = results.get("run_times", [])
    if not times:
        return NOT_RECORDED
    seconds = sum(t["seconds"] for t in times)
    runs = sum(t["runs"] for t in times)
    workers = sorted({t["workers"] for t in times})
    load = max(t["load_average_1min"] for t in times)
    return (f"{fmt(seconds / 60)} min for {runs} runs ({'/'.join(map(str, workers))} workers, "
            f"load ≤ {load:g})")


def studies_table() -> str:
    """The studies: what each reproduces, its command, outputs and recorded run time."""
    lines = [_begin("studies"),
             "| study | reproduces | command | outputs | run time, paper's dynamics | "
             "run time, full physics |", "|---|---|---|---|---|---|"]
    for study, (what, cmd, outputs) in STUDIES.items():
        lines.append(f"| `{study}` | {what} | `{cmd}` | {outputs} | {run_time('paper', study)} "
                     f"| {run_time('full', study)} |")
    lines.append(END)
    return "\n".join(lines)


def portable(command: str) -> str:
    """A recorded command as a user runs it: the machine's folders become placeholders (DATA
    for a data folder, OLD_CHECKOUT for a baseline worktree)."""
    import re

    command = re.sub(r"--data /\S+", "--data DATA", command)
    return re.sub(r"--baseline /\S+", "--baseline OLD_CHECKOUT", command)


def _benchmark(name: str) -> dict | None:
    path = BENCHMARKS / f"{name}.json"
    return json.loads(path.read_text()) if path.is_file() else None


PERFORMANCE_TOPICS = (
    ("Simulator and statics", ("simulate", "statics", "intervals", "cflags", "parameters",
                               "robustness")),
    ("Nonlinear MPC on the rod model", ("nmpc", "prediction_model", "rti")),
    ("Koopman MPC and learned models", ("mpc", "learned_rti", "mechanical_rollout")),
    ("Data collection", ("collect",)),
    ("Calibration", ("calibration",)),
)
"""The performance page's sections and the benchmarks (results-file stems, or their prefixes
before ``_``) that each holds; a benchmark of none goes under "Other"."""
CELL = 80
"""The widest cell of the performance tables, characters."""


def _topic(stem: str) -> str:
    for title, prefixes in PERFORMANCE_TOPICS:
        if any(stem == p or stem.startswith(p + "_") for p in prefixes):
            return title
    return "Other"


def wrap_cell(text: str, width: int = CELL) -> list[str]:
    """``text`` in pieces of at most ``width`` characters, cut after "; " or ", " (else after
    a space; a single word longer than ``width`` is cut)."""
    pieces, rest = [], text.strip()
    while len(rest) > width:
        cut = max(rest.rfind(sep, 0, width) for sep in ("; ", ", ")) + 1
        if cut < width // 2:  # no separator in the second half: after the last space
            cut = rest.rfind(" ", 0, width) if " " in rest[:width] else width
        pieces.append(rest[:cut].strip())
        rest = rest[cut:].strip()
    return pieces + [rest]


def wrapped_rows(cells: list[str], width: int = CELL) -> list[str]:
    """One table row as Markdown lines: a cell longer than ``width`` goes on in the same column
    of the lines below (the other cells empty there)."""
    columns = [wrap_cell(c, width) for c in cells]
    return ["| " + " | ".join(col[i] if i < len(col) else "" for col in columns) + " |"
            for i in range(max(len(col) for col in columns))]


def _top_level_parts(text: str) -> list[str]:
    """``text`` split at the ", " outside parentheses."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch == "(") - (ch == ")")
        if depth == 0 and text.startswith(", ", i):
            parts.append(text[start:i])
            start = i + 2
    return parts + [text[start:]]


def _common_parts(texts: list[str]) -> tuple[str, str]:
    """The longest "…, " head and ", …" tail that all of ``texts`` share (a benchmark's
    common conditions), leaving each text at least one part of its own."""
    if len(texts) < 2:
        return "", ""
    parts = [_top_level_parts(t) for t in texts]
    n = 0
    while all(len(p) > n + 1 for p in parts) and len({tuple(p[-n - 1:]) for p in parts}) == 1:
        n += 1
    k = 0
    while (all(len(p) > n + k + 1 for p in parts)
           and len({tuple(p[:k + 1]) for p in parts}) == 1):
        k += 1
    return ", ".join(parts[0][:k]), ", ".join(parts[0][len(parts[0]) - n:]) if n else ""


def benchmark_section(name: str, result: dict) -> list[str]:
    """One benchmark's table: what, measured, target; its conditions, machine load and
    command once, below it."""
    rows = result.get("rows", [])
    whats = [row["what"] for row in rows]
    head, common = _common_parts(whats)
    load = result.get("load_average_1min")
    load = (result.get("note", "machine load not recorded") if load is None else
            f"machine load {load} (1 min) on {result.get('machine', '?')}")
    lines = ["| benchmark | measured | target |", "|---|---|---|"]
    for row, what in zip(rows, whats, strict=True):
        short = what[len(head) + 2 if head else 0:len(what) - (len(common) + 2 if common else 0)]
        lines += wrapped_rows([short, row["measured"], row.get("target", "—")])
    conditions = ", ".join(c for c in (head, common) if c)
    conditions = f"{conditions}; " if conditions else ""
    below = [f"{conditions}{load}:", f"`{portable(result['command'])}`", ""]
    return [f"**{name}**", "", *lines, "", *below]


def performance_table() -> str:
    """The benchmarks' figures (from benchmarks/results/*.json): a section per topic, a table
    per benchmark with its command below it, no cell over :data:`CELL` characters."""
    sections: dict[str, list[str]] = {title: [] for title, _ in PERFORMANCE_TOPICS}
    for name in sorted(p.stem for p in BENCHMARKS.glob("*.json")):
        result = _benchmark(name)
        if result and result.get("rows"):
            sections.setdefault(_topic(name), []).extend(benchmark_section(name, result))
    lines = [_begin("performance"), ""]
    for title, body in sections.items():
        if body:
            lines += [f"## {title}", "", *body]
    lines.append(END)
    return "\n".join(lines)


ACCURACY_VARIANTS = ("u, not projected", "Δu, not projected", "Δu, projected",
                     "Δu, projected (measured base frames)", "Δu, projected, LASSO")


def accuracy_table() -> str:
    """World-frame prediction MSE at horizons 10 / 50 of every robot and variant, for both
    dynamics (koopman_accuracy_table.json)."""
    lines = [_begin("accuracy"),
             "| dynamics | robot | " + " | ".join(ACCURACY_VARIANTS) + " |",
             "|---|---|" + "---|" * len(ACCURACY_VARIANTS)]
    for dynamics, label in (("paper", "paper's"), ("full", "full")):
        path = RESULTS[dynamics] / "koopman_accuracy_table.json"
        if not path.is_file():
            lines.append(f"| {label} | not run | " + " | ".join("" for _ in ACCURACY_VARIANTS)
                         + " |")
            continue
        for robot, variants in json.loads(path.read_text())["mse_at_horizon"].items():
            cells = [f"{fmt(v['10'])} / {fmt(v['50'])}" if (v := variants.get(name)) else "–"
                     for name in ACCURACY_VARIANTS]
            lines.append(f"| {label} | {robot} | " + " | ".join(cells) + " |")
    lines.append(END)
    return "\n".join(lines)


def nmpc_variants_table() -> str:
    """The RTI's variants on the tuning targets (studies/results/nmpc_terminal.json): median
    final RMS in mm per robot, with the median per-target ratio to the plain RTI."""
    path = RESULTS["full"] / "nmpc_terminal.json"
    lines = [_begin("nmpc-variants")]
    if not path.is_file():
        return "\n".join([*lines, "not run yet", END])
    results = json.loads(path.read_text())
    robots = list(results["table"])
    lines += ["| variant | " + " | ".join(r.replace("tendon_", "").replace("seg", " seg.")
                                          for r in robots) + " |",
              "|---|" + "---|" * len(robots)]
    most = max(row["targets"] for rows in results["table"].values() for row in rows.values())
    for variant in results["variants"]:
        cells = []
        for robot in robots:
            row = results["table"][robot].get(variant)
            if row is None:
                cells.append("–")
                continue
            median = row["median_final_rms_mm"]
            cell = "failed" if median is None else f"{median:.3g}"
            ratio = row["median_ratio_to_plain_rti"]
            if ratio is not None and variant != "RTI, 0.5 s horizon":
                cell += f" ({ratio:.2f}×)"
            if row["targets"] < most:
                cell += f" [{row['targets']}]"
            cells.append(cell)
        lines.append(f"| {variant.removeprefix('RTI, ')} | " + " | ".join(cells) + " |")
    return "\n".join([*lines, END])


#: page → (block name, generator)
BLOCKS: dict[Path, tuple[str, Callable[[], str]]] = {
    ROOT / "docs" / "reproducing.md": ("studies", studies_table),
    ROOT / "docs" / "performance.md": ("performance", performance_table),
    ROOT / "docs" / "koopman.md": ("accuracy", accuracy_table),
    ROOT / "docs" / "control.md": ("nmpc-variants", nmpc_variants_table),
}


def current_block(text: str, name: str) -> str | None:
    """The generated block ``name`` in ``text``, or None."""
    begin = _begin(name)
    if begin not in text:
        return None
    start = text.index(begin)
    return text[start:text.index(END, start) + len(END)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--write", action="store_true", help="replace the blocks in the pages")
    args = parser.parse_args(argv)
    status = 0
    for page, (name, generate) in BLOCKS.items():
        new = generate()
        if not args.write:
            print(new)
            continue
        text = page.read_text()
        old = current_block(text, name)
        if old is None:
            print(f"{page} has no generated block {name!r}", file=sys.stderr)
            status = 1
            continue
        page.write_text(text.replace(old, new))
        print(f"updated {name} in {page}")
    return status


if __name__ == "__main__":
    sys.exit(main())
