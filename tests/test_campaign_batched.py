"""Campaign runs as the copies of a batched env give the per-run rows (heatmon/campaign/batched.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import heatmon.campaign as cp
from heatmon.campaign.batched import batch_key, group_tasks, run_batch
from heatmon.campaign.runner import DEFAULT_BATCH

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

# every column that is not a time, a place or an error
EQUAL = ["T_f", "T_n", "T_o", "V", "A", "solve_count", "solver_failures",
         "safety_interventions", "safety_intervention_rate", "qp_failures",
         "safety_violations", "violations_collision", "violations_boundary",
         "violations_no_fly", "min_distance_collision", "min_distance_boundary",
         "min_distance_no_fly", "v_xy_peak", "cost"]


def _design(**kw) -> cp.CampaignDesign:
    d = {"name": "batched", "scenario": str(CONFIGS / "campaign_scenario.yaml"),
         "controllers": ["nmpc", {"name": "ptf", "policy": "ptf",
                                  "kwargs": {"k": 100, "beta": 2.0885475648548275}},
                         {"name": "hover", "policy": "hover"}],
         "M": [3, 5], "replicates": 3, "duration": 2.0, "base_seed": 7}
    d.update(kw)
    return cp.load_design(d)


def _stats_without_times(row: cp.RunResult) -> dict:
    return {k: v for k, v in row.stats.items() if "time" not in k}


def test_batched_rows_equal_per_run_rows():
    tasks = cp.build_tasks(_design(M=[3]))
    groups = group_tasks(tasks, 2)
    assert [len(g) for g in groups] == [2, 2, 2, 1, 1, 1]  # 3 replicates: 2 + 1 per level
    assert all(len({batch_key(t) for t in g}) == 1 for g in groups)
    batched = {r.run_id: r for g in groups for r in run_batch(g)}
    for task in tasks:
        one, many = cp.run_one(task), batched[task.run_id]
        assert one.error is None and many.error is None, (one.error, many.error)
        for col in EQUAL:
            a, b = getattr(one, col), getattr(many, col)
            if a is None or b is None:
                assert a is b, (task.run_id, col)
            else:
                # bit for bit: the batched kernel runs the scalar math (vector_math=False)
                assert b == a or (b != b and a != a), (task.run_id, col, a, b)
        assert _stats_without_times(many) == _stats_without_times(one), task.run_id
        assert many.cpu_time > 0 and many.wall_time > 0


def test_the_default_batch_holds_every_replicate_of_a_cell():
    """The packaged Sec. VII design: one group per controller and M, its 30 runs."""
    tasks = cp.build_tasks(cp.load_design("campaign"))
    groups = group_tasks(tasks, DEFAULT_BATCH)
    assert len(tasks) == 180 and [len(g) for g in groups] == [30] * 6
    assert sorted({(g[0].controller, g[0].M) for g in groups}) == [
        (c, m) for c in ("nmpc", "ptf") for m in (5, 7, 9)]
    assert all({(t.controller, t.M) for t in g} == {(g[0].controller, g[0].M)} for g in groups)


def test_tasks_the_batch_cannot_take_run_alone(tmp_path):
    design = _design(controllers=["ptf", {"name": "esc", "policy": "ptf",
                                          "kwargs": {"deadlock": True}}], M=[3])
    tasks = cp.build_tasks(design, tmp_path, keep_trajectories=True)
    assert {batch_key(t) for t in tasks} == {None}  # kept trajectories: the per-run file
    tasks = cp.build_tasks(design)
    esc = [t for t in tasks if t.controller == "esc"]
    rows = run_batch(esc)  # the batched PTF runs the escape's detection; no stall: batched
    assert [r.run_id for r in rows] == [t.run_id for t in esc]
    for row, task in zip(rows, esc):
        assert row.error is None
        assert row.T_o == pytest.approx(cp.run_one(task).T_o, rel=1e-12)


def test_campaign_batched_store_equals_per_run_store(tmp_path):
    # the campaign's controllers (the NMPC and a tuned PTF) and hover; every replicate of a
    # cell in one env (the default batch holds a cell's 30)
    design = _design(M=[3, 4], replicates=3, duration=1.5)
    one = cp.run_campaign(design, tmp_path / "one", workers=0, progress=False,
                          analyze_at_end=False, batch=1)
    many = cp.run_campaign(design, tmp_path / "many", workers=0, progress=False,
                           analyze_at_end=False, batch=3)
    assert one["complete"] and many["complete"] and many["done"] == one["done"] == 18
    a = cp.load_results(tmp_path / "one").set_index("run_id").sort_index()
    b = cp.load_results(tmp_path / "many").set_index("run_id").sort_index()
    assert list(a.index) == list(b.index)
    # bit for bit (assert_array_equal takes NaN == NaN)
    np.testing.assert_array_equal(b[list(cp.METRICS)].to_numpy(float),
                                  a[list(cp.METRICS)].to_numpy(float))
    for col in EQUAL:  # counts and safety columns too; NULL where the per-run row has NULL
        assert (b[col].isna() == a[col].isna()).all(), col
        np.testing.assert_array_equal(b[col].dropna().to_numpy(float),
                                      a[col].dropna().to_numpy(float), err_msg=col)
    # a rerun finds every run stored: nothing to do
    again = cp.run_campaign(design, tmp_path / "many", workers=0, progress=False,
                            analyze_at_end=False, batch=3)
    assert again["skipped"] == 18 and again["done"] == 0


def test_a_copy_whose_robot_stalls_is_run_by_itself():
    # a detector that fires at once (any speed counts as slow, no rise needed): every copy
    # stalls, so each row must be the per-run path's, escape included
    hair = {"mode": "escape", "speed": 100.0, "window": 0.5, "require_intent": False,
            "heading_angle": 180.0}
    design = _design(controllers=[{"name": "esc", "policy": "ptf",
                                   "kwargs": {"deadlock": hair}}], M=[3], replicates=2)
    tasks = cp.build_tasks(design)
    assert len({batch_key(t) for t in tasks}) == 1 and None not in {batch_key(t) for t in tasks}
    rows = run_batch(tasks)
    for row, task in zip(rows, tasks):
        one = cp.run_one(task)
        assert row.error is None and one.error is None
        assert row.T_o == pytest.approx(one.T_o, rel=1e-12)
        assert _stats_without_times(row) == _stats_without_times(one)
        assert row.stats["uav_0.deadlock_detections"] > 0  # the per-run policy's detector


@pytest.mark.parametrize("what", ["p", "cost", "xi"])
def test_a_copy_that_turns_non_finite_is_run_by_itself(monkeypatch, what):
    """A copy whose positions, period cost or heats turn non-finite at one step is run
    again by the per-run path (its row finite and the per-run one); the others stay."""
    from heatmon_env.vector.batch import BatchWorld

    design = _design(controllers=["ptf"], M=[3], replicates=2, duration=1.0)
    tasks = cp.build_tasks(design)
    step = BatchWorld.step

    def poisoned(self, cp_):
        res = step(self, cp_)
        if int(self.steps[0]) == 5:  # copy 1, one step
            if what == "p":
                self.p[1, 0, 0] = np.nan
            elif what == "cost":
                res["cost"][1] = np.inf
            else:
                self.xi[1, 0] = np.nan
        return res

    monkeypatch.setattr(BatchWorld, "step", poisoned)
    rows = run_batch(tasks)
    monkeypatch.undo()
    for row, task in zip(rows, tasks):
        one = cp.run_one(task)
        assert row.error is None and np.isfinite(row.V) and np.isfinite(row.cost)
        assert row.cost == pytest.approx(one.cost, rel=1e-12)
        assert row.T_o == pytest.approx(one.T_o, rel=1e-12)


def test_batched_ptf_rows_are_the_per_run_rows_bit_for_bit():
    """20 s of the PTF on the campaign map: long enough that libmvec's vector exp/tanh would
    move the cost's last bits; the campaign's batch runs the kernel's scalar math."""
    design = _design(controllers=[{"name": "ptf", "policy": "ptf",
                                   "kwargs": {"k": 100, "beta": 2.0885475648548275}}],
                     M=[5], replicates=3, duration=20.0)
    tasks = cp.build_tasks(design)
    rows = run_batch(tasks)
    for row, task in zip(rows, tasks):
        one = cp.run_one(task)
        assert row.error is None and one.error is None
        assert (row.cost, row.T_o, row.V) == (one.cost, one.T_o, one.V), task.run_id
