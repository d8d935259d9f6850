"""What a controller counts of its rescues reaches every run record, summary, diagnosis and
table (issue #35: model_stalls, model_resets and capped solves were dropped on the way)."""

import sys
import threading
from multiprocessing import Pipe
from pathlib import Path

import numpy as np

import rodocp
from rodocp.control import TargetTensions, random_target, run_closed_loop
from rodocp.control.closed_loop import COUNTERS, ClosedLoopResult
from rodocp.control.diagnosis import diagnose
from rodocp.control.linear_mpc import ControlStep

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "studies"))
sys.path.insert(0, str(ROOT / "tools"))


class Rescued(TargetTensions):
    """Holds the target's tensions and says it was rescued: a stalled model, a reset, caps."""

    def reset(self, measurement, target, tensions=None):
        super().reset(measurement, target, tensions)
        self.cut_short, self.model_resets, self.model_stalls = 0, 0, 0

    def control(self, measurement):
        step = super().control(measurement)
        self.cut_short += 1
        self.model_stalls += 2
        self.model_resets = 1
        return step


def test_every_run_records_the_controllers_counters():
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    target = random_target(robot, 0)
    summary = run_closed_loop(robot, Rescued(robot.num_tendons), target, 3).summary()
    assert {k: summary[k] for k in COUNTERS} == {"cut_short": 3, "model_resets": 1,
                                                 "model_stalls": 6, "refits": None}
    plain = run_closed_loop(robot, TargetTensions(robot.num_tendons), target, 2).summary()
    # a controller that counts nothing says so: None, never 0
    assert {k: plain[k] for k in COUNTERS} == dict.fromkeys(COUNTERS)


def _result(stalls: int, replans: int = 10) -> ClosedLoopResult:
    mse = np.linspace(1e-2, 1e-4, replans + 1)  # a run that did reduce the error
    return ClosedLoopResult(mse, np.zeros((replans, 3)), np.zeros(replans), np.zeros(replans),
                            0, np.zeros((replans + 1, 10, 3)), None, 0.01,
                            statuses=["ok"] * replans, succeeded=[True] * replans,
                            counters={"cut_short": 0, "model_resets": 0,
                                      "model_stalls": stalls, "refits": None})


def test_a_run_whose_model_stalled_at_most_re_plans_failed():
    assert diagnose(object(), _result(stalls=5)) is None  # half: still a run
    cause = diagnose(object(), _result(stalls=6))
    assert cause.startswith("the prediction model stalled at 6 of 10 re-plans")


def test_summaries_sum_the_counters_and_never_invent_a_zero():
    from rodocp.compare.summary import counter_totals

    runs = [{"cut_short": 2, "model_resets": 0, "model_stalls": 1, "refits": 0,
             "replans": 9, "commit": "abc"},
            {"cut_short": 3, "model_resets": 1, "model_stalls": 0, "refits": 4,
             "replans": 9, "commit": "abc"}]
    assert counter_totals(runs) == {"cut_short_solves": 5, "model_resets": 1,
                                    "model_stalls": 1, "refits": 4, "counters_recorded": True,
                                    "commits": ["abc"]}
    older = [runs[0], {"cut_short": 1}]  # logged before it recorded stalls and resets
    totals = counter_totals(older)
    assert totals["cut_short_solves"] == 3 and totals["model_stalls"] is None
    assert totals["commits"] == ["abc", "not recorded"] and not totals["counters_recorded"]
    # a run that stopped before its controller ran counted nothing: the others' totals stand
    from rodocp.compare.runs import failed_record

    stopped = failed_record({"commit": "abc"}, 0.0, "target: no statics", "no target")
    assert counter_totals([*runs, stopped])["refits"] == 4
    # a controller that keeps no counter has None, not 0
    rti = [dict(r, refits=None) for r in runs]
    assert counter_totals(rti)["refits"] is None and counter_totals(rti)["model_stalls"] == 1


def test_the_tables_say_where_runs_stalled_or_were_capped():
    import results_table

    row = {"runs": 20, "failed_runs": 0, "final_rms_mm_median": 2.9, "final_rms_mm_p90": 5.7,
           "cut_short_solves": 4, "model_resets": 0, "model_stalls": 3}
    assert results_table.quality_cell(row, 0.5, 20) == "2.9 (5.7), 3 stalled, 4 capped"
    assert results_table.quality_cell(dict(row, cut_short_solves=0, model_stalls=0), 0.5,
                                      20) == "2.9 (5.7)"
    assert results_table.unrecorded([{"runs": 1}]) and not results_table.unrecorded([row])


class _FakeRTI:
    """The worker's RTI, reduced to what it reports (no model to build)."""

    def __init__(self, robot, **kwargs):
        self.model_resets, self.model_stalls, self.refreshed = 2, 5, [True]
        self.prediction, self.u_prev, self._V0 = self, np.zeros(3), np.zeros(3)

    def reset(self, *args):
        pass

    def save_state(self):
        return None

    def points(self):
        return np.zeros(3)

    @property
    def sim(self):
        return self

    def prepare(self, *args):
        return None


def test_the_parallel_rtis_worker_sends_its_stalls_back(monkeypatch):
    import rodocp.control.rti_parallel as rti_parallel

    monkeypatch.setattr(rti_parallel, "RealTimeNMPC", _FakeRTI)
    here, there = Pipe()
    worker = threading.Thread(target=rti_parallel._serve, args=(there, None, {}), daemon=True)
    worker.start()
    assert here.poll(10) and here.recv() == "ready"
    here.send(("reset", None, None, None))
    assert here.poll(10), "the worker sent nothing back"
    qp, points, seconds, counts, refreshed = here.recv()
    assert counts == (2, 5)  # model_resets, model_stalls
    here.send(("stop",))
    worker.join(timeout=5)


def test_control_step_is_unchanged():
    # the counters travel in the controller and the result, not in every step
    assert "model_stalls" not in ControlStep.__dataclass_fields__


def test_a_row_of_an_older_summary_is_judged_by_todays_rule():
    """Issue #45: one counting rule for every table, also for a results file summarized before
    it (the learned model's rows, whose study ran no open loop)."""
    from rodocp.compare.summary import rejudge

    row = {"runs": 3, "failed_runs": 0, "seeds": [0, 1, 2], "final_rms_mm": [1.0, 5.0, 2.0],
           "final_rms_mm_median": 2.0, "final_rms_mm_p90": 4.4}
    open_loop = {"seeds": [0, 1, 2, 3], "final_rms_mm": [3.0, 4.0, 3.0, 9.0]}
    judged = rejudge(row, open_loop, "x")
    assert judged["failed_runs"] == 1 and judged["failures"][0]["seed"] == 1
    assert judged["final_rms_mm_median"] == 2.0 and judged["final_rms_mm_p90"] is None
    assert rejudge(judged, open_loop, "x") is judged  # already counted: as it is
