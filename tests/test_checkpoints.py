"""Checkpoints of a rollout: the run so far, policy statistics as arrays, cheap to write."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from agents.base import Policy, SolverStats, TeamPolicy, make_policy
from heatmon import Trajectory, simulate

CFG = str(Path(__file__).resolve().parent.parent / "configs" / "single_uav.yaml")
ARRAYS = ("t", "p", "v", "p_ref", "xi", "cost", "reward", "control_points", "interventions",
          "qp_failures")


class _Counting(Policy):
    """Hovers; reports per-solve statistics of every kind the file stores (a None among
    the floats for every third solve, as the NMPC's cost terms of a failed solve)."""

    action_mode = "velocity"

    def __init__(self) -> None:
        self.k = 0

    def act(self, observation, info):
        self.k += 1
        return np.zeros(3)

    def stats(self) -> SolverStats:
        k = range(self.k)
        return SolverStats(
            steps=self.k, solves=self.k, solve_time=[0.001 * (i + 1) for i in k],
            solve_cpu_time=[0.0005 * i for i in k], iterations=[i % 3 for i in k],
            status=["ok" if i % 3 else "failed: qp" for i in k],
            extra={"success": [bool(i % 3) for i in k],
                   "terms": {"heat": [None if i % 3 == 0 else 0.5 * i for i in k]},
                   "nested": [[1.0, 2.0], None], "label": "hover"})


def _stats_equal_prefix(part: SolverStats, full: SolverStats, n: int) -> None:
    assert part.steps == n and part.solves == n
    for name in ("solve_time", "solve_cpu_time", "iterations", "status"):
        assert getattr(part, name) == getattr(full, name)[:n], name
    assert part.extra["success"] == full.extra["success"][:n]
    assert part.extra["terms"]["heat"] == full.extra["terms"]["heat"][:n]
    assert part.extra["nested"] == [[1.0, 2.0], None] and part.extra["label"] == "hover"


def test_checkpoints_hold_the_run_so_far_and_the_last_write_the_whole_run(tmp_path):
    ck = tmp_path / "ck.npz"
    seen: list[Trajectory] = []

    class Watch(_Counting):  # what a reader finds in the file while the run goes on
        def act(self, observation, info):
            if ck.exists() and (not seen or seen[-1].n_samples != Trajectory.load(ck).n_samples):
                seen.append(Trajectory.load(ck))
                with zipfile.ZipFile(ck) as z:  # a checkpoint is not compressed
                    assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}
            return super().act(observation, info)

    final = simulate(CFG, TeamPolicy(lambda a: Watch(), ["uav_0"]), duration=1.0,
                     checkpoint=ck, checkpoint_every=5)
    assert [s.n_samples for s in seen] == [6, 11, 16]
    back = Trajectory.load(ck)
    assert back.n_samples == 21 and not back.interrupted
    with zipfile.ZipFile(ck) as z:  # the complete run is compressed, its stats as arrays
        infos = {i.filename: i for i in z.infolist()}
        assert infos["p.npy"].compress_type == zipfile.ZIP_DEFLATED
        assert "stats__0.solve_time.npy" in infos and "stats__0.extra.terms.heat.npy" in infos
        meta = json.loads(str(np.load(ck)["meta_json"]))
    assert meta["policy_stats"]["uav_0"]["solve_time"] == {"__array__": "stats__0.solve_time"}
    for part in seen:  # every checkpoint is the beginning of the complete run
        n = part.n_samples
        assert part.interrupted
        for name in ARRAYS:
            np.testing.assert_array_equal(getattr(part, name), getattr(final, name)[:n])
        _stats_equal_prefix(part.policy_stats["uav_0"], final.policy_stats["uav_0"], n - 1)
    assert back.policy_stats == final.policy_stats  # None, bools, ints, strings kept
    assert back.policy_stats["uav_0"].extra["terms"]["heat"][:4] == [None, 0.5, 1.0, None]


def test_a_killed_run_resumes_reading_at_its_last_checkpoint(tmp_path):
    """A run stopped between checkpoints (as a killed process) leaves its last checkpoint:
    at most one interval lost; what is there equals the same run simulated in full."""
    ck = tmp_path / "ck.npz"

    class Dies(_Counting):
        def act(self, observation, info):
            if self.k == 13:  # after the checkpoints of steps 5 and 10, before 15
                raise SystemExit("killed")
            return super().act(observation, info)

    try:
        simulate(CFG, TeamPolicy(lambda a: Dies(), ["uav_0"]), duration=1.0, checkpoint=ck,
                 checkpoint_every=5)
    except SystemExit:
        pass
    left = Trajectory.load(ck)
    assert left.interrupted and left.n_samples == 11  # steps 0..10: three steps lost
    full = simulate(CFG, TeamPolicy(lambda a: _Counting(), ["uav_0"]), duration=1.0)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(left, name), getattr(full, name)[:11])
    _stats_equal_prefix(left.policy_stats["uav_0"], full.policy_stats["uav_0"], 10)
    assert left.metrics().T_f >= 0.0  # a loadable run: its metrics are computed


def test_nmpc_checkpoint_round_trips_its_statistics(tmp_path):
    team = make_policy("nmpc", ["uav_0"], stats="full")
    traj = simulate(CFG, team, duration=0.5, checkpoint=tmp_path / "ck.npz", checkpoint_every=4)
    back = Trajectory.load(tmp_path / "ck.npz")
    st, bk = traj.policy_stats["uav_0"], back.policy_stats["uav_0"]
    assert bk == st and bk.solves == 10
    assert bk.extra["cost_terms"]["heat"] == st.extra["cost_terms"]["heat"]
    assert [s is None for s in bk.extra["candidate_scores"]] == [k % 4 != 0 for k in range(10)]
