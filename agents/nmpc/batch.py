"""The NMPC over the copies of a batched env: one real-time iteration per copy in one C call.

:class:`BatchNMPC` is :class:`agents.nmpc.NMPCPolicy` for every agent of the B copies of a
:class:`heatmon_env.vector.BatchHeatMonitoringEnv`. Per control period and agent index
``j`` it fills the B parameter vectors in arrays, shifts the B previous curves, and
solves the B problems with the compiled real-time iteration (``functions["rti"]``)
mapped over the copies (``casadi.Function.map``): one C call, the same C function per
column, so each copy's solution is the per-agent policy's. What happens rarely stays per
copy and reuses the per-agent code: the candidate scoring of the warm start (every
:data:`~agents.nmpc.warm_start.MULTISTART_PERIOD` solves, and after a failure) and the
full ``sqp`` solve that answers a failed iteration.

It takes the policy's options (``NMPCPolicy(**options)``) and needs ``solver="rti"``
compiled (a C compiler) (:func:`batchable_options`). Stalls are detected in the batch
(:class:`agents.deadlock_batch.BatchStallDetector`); a copy with a detection is to be run
again by the per-agent policy (:meth:`BatchNMPC.rerun`), so the escape is never batched;
the cost terms the per-agent policy evaluates after each
solve for its statistics are not evaluated (they change no action).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from heatmon_env import bezier

from ..base import SolverStats
from ..deadlock_batch import BatchStallDetector, batchable
from .calls import BufferedCall
from .formulation import SLACK_L1, SLACK_L2
from .policy import NMPCPolicy
from .rti import QP_OK
from .solvers import ACCEPTED_STATUSES
from .warm_start import MULTISTART_PERIOD, N_CANDIDATES, best_candidate, candidates

if TYPE_CHECKING:  # pragma: no cover
    from heatmon_env.vector import BatchHeatMonitoringEnv

__all__ = ["BatchNMPC", "batchable_options"]

F = NDArray[np.float64]


def batchable_options(policy: NMPCPolicy) -> str | None:
    """None when ``policy`` (reset) can run batched, else why not (one line)."""
    pr = policy.problem
    if pr is None or pr.structure.solver != "rti" or pr.functions is None:
        return "solver: the batched NMPC runs solver 'rti' only"
    if not pr.functions.compiled:
        return "solver: the batched NMPC needs the compiled real-time iteration (a C compiler)"
    if getattr(policy, "stats_level", "lean") != "lean":
        return "stats: the batched NMPC records the lean statistics only"
    if not batchable(policy.deadlock):
        return f"deadlock.mode: the batched NMPC does not run mode {policy.deadlock.mode!r}"
    return None


class _Agent:
    """The batched state of agent index ``j`` over the B copies."""

    def __init__(self, pol: NMPCPolicy, B: int, world: Any, j: int) -> None:
        self.pol, self.j = pol, j
        pr = pol.problem
        self.st, self.form = pr.structure, pr.formulation
        form, sl = self.form, self.form.slices
        self.sl = sl
        self.P = np.tile(pol._p, (B, 1))  # the per-agent parameter buffer, one row per copy
        self.P[:, sl["gains"]] = world.gains.transpose(0, 2, 1).reshape(B, -1)
        self.P[:, sl["poi"]] = world.poi_xy.reshape(B, -1)
        self.lam_x = np.zeros((B, form.lbx.size))
        self.lam_g = np.zeros((B, form.lbg.size))
        self.rti = BufferedCall(pr.functions["rti"].map(B))
        self.scorer = BufferedCall(pr.scorer.map(B))  # every copy's candidates in one call
        self.rti.args[3][:] = float(pol.config.rti_iterations)
        self.shift = pol._warm_start.shift(self.st, np.eye(4))  # bezier.resample's map
        self.calls = 0
        self.last_ok = np.ones(B, bool)
        self.failures = np.zeros(B, np.int64)
        self.fallbacks = np.zeros(B, np.int64)
        self.times: list[float] = []
        self.cpu: list[float] = []
        self.iters: list[NDArray[np.int64]] = []
        self.status: list[list[str]] = []
        self.success: list[NDArray[np.bool_]] = []


class BatchNMPC:
    """The NMPC of every agent of B copies (module docstring).

    Parameters
    ----------
    **options
        As for :class:`agents.nmpc.NMPCPolicy` (``trust`` included).
    """

    action_mode = "bezier"

    def __init__(self, **options: Any) -> None:
        self.options = options
        NMPCPolicy(**options)  # the options checked as the per-agent policy checks them

    def reset(self, env: BatchHeatMonitoringEnv) -> None:
        """Build (or take from the cache) each agent's problem; every copy starts afresh.

        Raises
        ------
        ValueError
            A setting the batch does not run (:func:`batchable_options`).
        """
        world, tmpl = env.world, env.template
        self.B, self.N = world.B, world.n
        agents = list(tmpl.possible_agents)
        self.agents: list[_Agent] = []
        for j, name in enumerate(agents):
            pol = NMPCPolicy(**self.options)
            pol.reset(tmpl, name)
            why = batchable_options(pol)
            if why is not None:
                raise ValueError(why)
            self.agents.append(_Agent(pol, self.B, world, j))
        self._h = world.h_weights.copy()
        det = self.agents[0].pol.deadlock
        self.detector = BatchStallDetector(det, (self.B, self.N))

    # ------------------------------------------------------------------ act
    def act(self, t: float, p: F, v: F, xi: F, poi_xy: F, control_points: F,
            theta: F | None = None) -> F:
        """Every agent's 12 control points, (B, N, 12).

        Parameters
        ----------
        t : float
            The copies' common time [s].
        p, v : ndarray, shape (B, N, 3)
        xi : ndarray, shape (B, M)
        poi_xy : ndarray, shape (B, M, 2)
        control_points : ndarray, shape (B, N, 4, 3)
            Every robot's curve issued at the last period.
        theta : ndarray, shape (B, N), optional
            Headings (UGVs; 0 for UAVs, the default).
        """
        B, N = self.B, self.N
        theta = np.zeros((B, N)) if theta is None else theta
        st0 = self.agents[0].st
        speed = np.hypot(v[..., 0], v[..., 1])
        cost = np.broadcast_to(np.vecdot(np.broadcast_to(self._h, xi.shape), xi * xi)[:, None],
                               speed.shape)
        dc = control_points[:, :, 3, :2] - control_points[:, :, 0, :2]
        self.detector.update(t, speed, cost, np.hypot(dc[..., 0], dc[..., 1]) / st0.horizon)
        out = np.zeros((B, N, 4, 3))
        for ag in self.agents:
            out[:, ag.j] = self._act_agent(ag, p, v, xi, poi_xy, control_points, theta)
        return out.reshape(B, N, 12)

    def _act_agent(self, ag: _Agent, p: F, v: F, xi: F, poi_xy: F, cps: F, theta: F) -> F:
        st, form, sl, j = ag.st, ag.form, ag.sl, ag.j
        pol = ag.pol
        d = st.d
        t0, c0 = time.perf_counter(), time.thread_time()
        P = ag.P
        prev = cps[:, j, :, :d]  # (B, 4, d): the own curves being executed
        P[:, sl["p0"]] = p[:, j, :d]
        P[:, sl["v0"]] = v[:, j, :d]
        P[:, sl["a0"]] = np.matmul(pol._acc_row, prev)  # (20)
        P[:, sl["theta0"]] = theta[:, j, None]
        P[:, sl["xi0"]] = xi
        P[:, sl["h"]] = pol._h * 1.0  # the escape's POI weights are 1 (detection only)
        P[:, sl["poi"]] = poi_xy.reshape(self.B, -1)
        if st.n_others:  # the others' curves, scenario order
            basis = form.others_basis
            others = [r for r in range(self.N) if r != j]
            po = P[:, sl["others"]].reshape(self.B, 2 * st.n_f + 1, st.n_others, 2)
            for k, r in enumerate(others):
                po[:, :, k, :] = np.matmul(basis, np.ascontiguousarray(cps[:, r, :, :2]))
            P[:, sl["others"]] = po.reshape(self.B, -1)
        if st.k_r > 0:
            P[:, sl["prev"]] = np.matmul(form.previous_basis, prev).reshape(self.B, -1)  # (17)
        # the starting points (agents.nmpc.warm_start.WarmStart)
        ag.calls += 1
        shifted = np.matmul(ag.shift, prev)  # (B, 4, d)
        x0 = np.concatenate([shifted[:, r] for r in st.free_rows] + [np.zeros((self.B, 1))],
                            axis=1)
        x0 = np.clip(x0, form.lbx, form.ubx)
        score = ~ag.last_ok if (ag.calls - 1) % MULTISTART_PERIOD else np.ones(self.B, bool)
        if score.all():
            x0 = self._best_candidates(ag, x0, shifted, P)
        elif score.any():  # after a failure between two scorings: that copy alone
            scorer = pol._call(pol.problem, "scorer")
            for e in np.flatnonzero(score):
                x0[e] = best_candidate(form, scorer, candidates(st, form, shifted[e], P[e]),
                                       P[e])
        call = ag.rti
        call.args[0][:] = x0
        call.args[1][:] = P
        call.args[2][:] = ag.lam_g
        call()
        x, lam_x, lam_g, info = (r.copy() for r in call.res)
        flag = info[:, 0].astype(int)
        ok = np.zeros(self.B, bool)
        for q in QP_OK:
            ok |= flag == q
        ok &= np.all(np.isfinite(x), axis=1)
        iters = info[:, 1].astype(np.int64)
        status = ["rti"] * self.B
        for e in np.flatnonzero(~ok):  # the full sqp solve from the same start
            ag.fallbacks[e] += 1
            xe, lxe, lge, stats = self._full_solve(ag, x0[e], P[e], e)
            s = str(stats.get("return_status", "unknown"))
            status[e] = f"rti_fallback: {s}"
            iters[e] = int(stats.get("iter_count", 0) or 0)
            good = (bool(stats.get("success", False)) or s in ACCEPTED_STATUSES) and bool(
                np.all(np.isfinite(xe)))
            x[e], lam_x[e], lam_g[e], ok[e] = xe, lxe, lge, good
        res = np.zeros((self.B, 4, 3))
        ag.lam_x[ok], ag.lam_g[ok] = lam_x[ok], lam_g[ok]
        ag.lam_x[~ok] = 0.0
        ag.lam_g[~ok] = 0.0
        state = np.zeros((self.B, 3, d))
        state[:, 0], state[:, 1] = P[:, sl["p0"]], P[:, sl["v0"]]
        if st.acc_continuity:
            state[:, 2] = P[:, sl["a0"]]
        nfix = pol._fixed_w.shape[0]
        res[:, :nfix, :d] = np.matmul(pol._fixed_w, state)
        res[:, nfix:, :d] = x[:, :st.n_free].reshape(self.B, -1, d)
        bad = np.flatnonzero(~ok)
        if bad.size:  # the failure fallback: the previous curve re-issued one period later
            ag.failures[bad] += 1
            res[bad] = 0.0
            res[bad, :, :d] = shifted[bad]
        ag.last_ok = ok
        ag.times.append(time.perf_counter() - t0)
        ag.cpu.append(time.thread_time() - c0)
        ag.iters.append(iters)
        ag.status.append(status)
        ag.success.append(ok.copy())
        return res

    def _best_candidates(self, ag: _Agent, x_shift: F, shifted: F, P: F) -> F:
        """Every copy's :func:`~agents.nmpc.warm_start.best_candidate` of its
        :func:`~agents.nmpc.warm_start.candidates`, the B scorings in one call.

        ``x_shift`` is the clipped shifted curve; the candidates use the unclipped one.
        """
        st, form, sl = ag.st, ag.form, ag.sl
        B, d = self.B, st.d
        x_sh = np.concatenate([shifted[:, r] for r in st.free_rows] + [np.zeros((B, 1))],
                              axis=1)
        a0 = P[:, sl["a0"]] if st.acc_continuity else None
        fixed = bezier.continuity_points(P[:, sl["p0"]], P[:, sl["v0"]], st.horizon, a0)
        cp = np.concatenate([fixed, x_sh[:, :st.n_free].reshape(B, -1, d)], axis=1)
        c1, c2 = cp[:, 1], cp[:, 2]
        reach = st.horizon * st.planar_speed / 3.0
        zero = np.zeros((B, 1))
        out = [x_sh, np.concatenate([c2, zero], axis=1) if st.acc_continuity
               else np.concatenate([c1, c1, zero], axis=1)]  # a stop
        xi = P[:, sl["xi0"]]
        poi = P[:, sl["poi"]].reshape(B, st.m, 2)
        order = np.argsort(-(P[:, sl["h"]] * xi**2), axis=-1)[:, :N_CANDIDATES - 2]
        rows = np.arange(B)
        for c in range(order.shape[1]):
            target = cp[:, 0].copy()
            target[:, :2] = poi[rows, order[:, c]]
            if d == 3:
                target[:, 2] = st.z_d
            base = c2 if st.acc_continuity else c1
            u = target - base
            n = np.maximum(np.sqrt(np.vecdot(u, u)), 1e-9)[:, None]  # as np.linalg.norm
            if st.acc_continuity:
                out.append(np.concatenate([c2 + reach * u / n, zero], axis=1))
            else:
                u = u / n
                out.append(np.concatenate([c1 + reach * u, c1 + 2 * reach * u, zero], axis=1))
        while len(out) < N_CANDIDATES:  # fewer POIs than candidate slots
            out.append(out[0])
        xs = np.clip(np.stack(out, axis=1), form.lbx, form.ubx)  # (B, K, n_x)
        sc = ag.scorer
        sc.args[0][...] = xs.reshape(B * N_CANDIDATES, -1)
        sc.args[1][...] = P
        sc()
        f = sc.res[0].reshape(B, N_CANDIDATES)
        g = sc.res[1].reshape(B, N_CANDIDATES, -1)
        viol = np.maximum(np.maximum(form.lbg - g, g - form.ubg), 0.0).max(axis=-1)
        score = f + SLACK_L1 * viol + SLACK_L2 * viol**2
        score[~np.isfinite(score)] = np.inf
        k = np.argmin(score, axis=1)
        x0 = xs[rows, k].copy()
        x0[:, -1] = viol[rows, k]
        return x0

    def _full_solve(self, ag: _Agent, x0: F, p: F, e: int) -> tuple[F, F, F, dict]:
        """Copy ``e``'s full solve with its multipliers (``NMPCPolicy._full_solve``)."""
        pol = ag.pol
        pol._lam_x[:], pol._lam_g[:] = ag.lam_x[e], ag.lam_g[e]
        try:
            res, stats = pol._full_solve(pol.problem, x0, p)
        except Exception as err:  # noqa: BLE001  (never crash a rollout)
            nan = np.full(x0.size, np.nan)
            return nan, ag.lam_x[e], ag.lam_g[e], {"return_status": f"exception: {err}"}
        return (np.asarray(res["x"], float).ravel().copy(), np.array(res["lam_x"]).ravel(),
                np.array(res["lam_g"]).ravel(), stats)

    # ------------------------------------------------------------------ stats
    def rerun(self, copy: int) -> bool:
        """Whether copy ``copy`` had a stall detection, so that its run is to be made again
        by :class:`NMPCPolicy` (whose escape and detection rule the batch does not model)."""
        return self.detector.detected(copy)

    def stats(self, copy: int) -> list[SolverStats]:
        """Copy ``copy``'s :meth:`NMPCPolicy.stats` of each agent, scenario order; each
        copy's solve time is its share (1 / B) of the batched call."""
        out = []
        for ag in self.agents:
            pr = ag.pol.problem
            times = np.asarray(ag.times) / self.B
            cpu = np.asarray(ag.cpu) / self.B
            det = self.detector.stats((copy, ag.j))
            extra: dict[str, Any] = {
                "solver": pr.structure.solver, "jit": bool(pr.jit_used),
                "compiled": bool(pr.compiled), "derivatives": pr.structure.derivatives,
                "rti_fallbacks": int(ag.fallbacks[copy]), "deadlock": det,
                "deadlock_detections": det["detections"],
                "success": [bool(s[copy]) for s in ag.success],
                "stats_level": "lean",  # the batch evaluates no cost terms nor scores
            }
            if times.size:
                extra["solve_time_median"] = float(np.median(times))
                extra["solve_time_p95"] = float(np.percentile(times, 95))
                extra["solve_time_max"] = float(times.max())
            out.append(SolverStats(
                steps=len(ag.times), solves=len(ag.times), failures=int(ag.failures[copy]),
                solve_time=times.tolist(), solve_cpu_time=cpu.tolist(),
                iterations=[int(i[copy]) for i in ag.iters],
                status=[s[copy] for s in ag.status], extra=extra))
        return out
