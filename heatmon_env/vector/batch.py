"""B copies of one scenario's world advanced together in numpy arrays.

:class:`BatchWorld` is :class:`heatmon_env.world.World` for a batch: the same period
(Bezier references (1), trackers (27), the CBF-QP (22)-(25) of
:class:`~heatmon_env.vector.barriers.BatchBarriers`, input bound (25), double integrator
(26), heats (4)-(6), (36) by RK4 at ``dt`` from the positions at the start, middle and end
of each physics step, the trapezoidal cost), written with the one-source definitions:
:func:`heatmon_env.robots.uav_tracking_law`, ``saturate``, ``double_integrator``,
:func:`heatmon_env.heat.heat_rise`, ``heat_decrement``, ``sigma``, ``rk4_step`` and
:class:`heatmon_env.safety.monitor.Monitor` take leading batch axes as they are.

Two backends run the batch path of a team of UAVs, with the same results: ``"compiled"``
(the default when a C compiler is available) evaluates the world's fused period compiled
to C over all copies in one call (:mod:`.compiled_period`: by default the kernel of
:mod:`.period_kernel`, vectors of copies; else the per-copy period mapped over them);
``"numpy"`` the equations above on arrays. Without a compiler the batch falls back to numpy, logs it once and
records why (:attr:`BatchWorld.fallback`).

The scalar path: a copy the batch cannot take -- a team with UGVs (every period), or a
period in which some robot's QP part has no certified exact solution and DAQP finds
neither the part's nor the coupled QP's solution (:mod:`.coupled`: the compiled period's
undecided copies are first redone step by step in the batch, their parts decided as the
world decides them; counted in :attr:`BatchWorld.coupled_periods`) -- is advanced by one
scalar :class:`World` loaded with that copy's state, exactly as the world itself falls
back from its fused period; such periods are counted (:attr:`BatchWorld.scalar_periods`).
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from .. import bezier
from ..heat import heat_decrement, heat_rise, l_max_for_area, rk4_step, sigma
from ..robots import double_integrator, saturate, uav_tracking_law
from ..scenario import Scenario, resolve_pois
from ..world import World, reference_weights
from .barriers import BatchBarriers
from .compiled_period import MappedPeriod, compiled_batch
from .coupled import CoupledFallback, filter_by_daqp
from .period_kernel import PeriodKernel

BACKENDS = ("auto", "compiled", "numpy")

__all__ = ["BatchWorld"]

log = logging.getLogger(__name__)

F = NDArray[np.float64]


class BatchWorld:
    """Heats, robots, safety layer and time of B copies of one scenario.

    Parameters
    ----------
    scenario : Scenario
    n_copies : int
        B.
    backend : {"auto", "compiled", "numpy"}
        How the batch path runs: ``"auto"`` compiled when a C compiler is available, else
        numpy (logged, :attr:`fallback`); ``"compiled"`` raises without one.
    threads : int
        Threads of the compiled backend's map over the copies (1: one after the other;
        more: the per-copy period mapped over threads, not the kernel).
    kernel : bool
        Compiled backend, one thread: the period kernel (:mod:`.period_kernel`); False:
        the per-copy compiled period mapped over the copies.
    vector_math : bool
        The kernel with libmvec's vector ``exp``/``tanh``/``pow`` where they link (the
        heats within ~1e-13 of the per-copy period, their last bits depending on the CPU's
        vector width); False: the scalar functions lane by lane, the per-copy period and
        the PettingZoo env to the last bit on every CPU (slower).

    Attributes
    ----------
    p, v : ndarray, shape (B, N, 3)
        Tracked points and their velocities.
    theta : ndarray, shape (B, N)
    xi : ndarray, shape (B, M)
    poi_xy : ndarray, shape (B, M, 2)
    control_points : ndarray, shape (B, N, 4, 3)
    steps : ndarray of int, shape (B,)
        Control periods since each copy's reset.
    backend : str
        The backend in use: ``"compiled"``, ``"numpy"``, or ``"scalar"`` (teams with UGVs).
    fallback : str or None
        Why ``"auto"`` fell back to numpy (None when it did not).
    compiled_form : str or None
        ``"kernel"`` or ``"mapped"`` (the compiled backend's form), None otherwise.
    """

    def __init__(self, scenario: Scenario, n_copies: int, backend: str = "auto",
                 threads: int = 1, kernel: bool = True, vector_math: bool = True) -> None:
        if n_copies < 1:
            raise ValueError(f"n_copies: must be >= 1, got {n_copies}")
        if backend not in BACKENDS:
            raise ValueError(f"backend: must be one of {BACKENDS}, got {backend!r}")
        if scenario.energy is not None:
            raise ValueError("energy: the batched env does not model batteries; use the"
                             " PettingZoo env (heatmon_env.parallel_env) for this scenario")
        self.scenario = scenario
        self.B = int(n_copies)
        self.scalar = World(scenario)  # the scalar path, loaded with one copy at a time
        w = self.scalar
        self.team, self.monitor = w.team, w.monitor
        self.n, self.m, self.n_sub, self.dt = w.n, w.m, w.n_sub, w.dt
        self.horizon = w.horizon
        self.use_safety = w.use_safety
        self.batch_ok = self.team.ugv.size == 0  # UGV plants: the scalar path
        self.barriers = (BatchBarriers(w.safety.table)
                         if self.batch_ok and self.use_safety else None)
        self._coupled = CoupledFallback(w.safety) if self.barriers is not None else None
        W = reference_weights(self.n_sub, self.dt, self.horizon)
        self._W = np.stack(W, axis=1)  # (n_sub, 3, 4): weights of p, p_dot, p_ddot
        self._a_max = self.team.limits.a_max[:, None]  # (N, 1)
        self.h_weights = w.h_weights
        B, n, m = self.B, self.n, self.m
        self.p = np.zeros((B, n, 3))
        self.v = np.zeros((B, n, 3))
        self.theta = np.zeros((B, n))
        self.xi = np.zeros((B, m))
        self.xi0 = np.zeros((B, m))
        self.poi_xy = np.zeros((B, m, 2))
        self.gains = np.zeros((B, 6, m))
        self.control_points = np.zeros((B, n, 4, 3))
        self.steps = np.zeros(B, int)
        kinds = self.monitor.kinds
        #: per kind, each copy's episode count of violations and smallest distance
        self.violations = {kd: np.zeros(B, int) for kd in kinds}
        self.min_distance = {kd: np.full(B, np.inf) for kd in kinds}
        #: per copy, this episode's robot-steps whose input the QP changed, per robot
        self.interventions = np.zeros((B, n), int)
        self.qp_failures = np.zeros(B, int)
        #: periods advanced by the scalar path (and by the batch path), since construction
        self.scalar_periods = 0
        self.batch_periods = 0
        #: of the batch path's, periods the compiled period left undecided that the batch
        #: redid step by step, deciding parts by DAQP (:mod:`.coupled`)
        self.coupled_periods = 0
        #: physics steps of a copy in which the compiled backend solved a QP (the numpy one
        #: counts the robot-steps solved in ``barriers.batch_solves``)
        self.compiled_solves = 0
        self.fallback: str | None = None
        self._mapped: MappedPeriod | PeriodKernel | None = None
        self.compiled_form: str | None = None
        self.backend = "scalar" if not self.batch_ok else "numpy"
        if self.batch_ok and backend != "numpy":
            if threads < 1:
                raise ValueError(f"threads: must be >= 1, got {threads}")
            fn, why = compiled_batch(self.scalar, B, threads, kernel, vector_math)
            if fn is not None:
                self._mapped = fn
                self.compiled_form = "kernel" if isinstance(fn, PeriodKernel) else "mapped"
                self.backend = "compiled"
            elif backend == "compiled":
                raise RuntimeError(f"backend 'compiled': {why}")
            else:
                self.fallback = why
                log.warning("batched env: %s; running the numpy backend", why)

    # ------------------------------------------------------------------ reset
    def reset(self, copies: NDArray[np.int64], rngs: list[np.random.Generator]) -> None:
        """Reset ``copies`` as :meth:`World.reset` does, drawing copy ``e``'s POIs from
        ``rngs[e]`` (:func:`heatmon_env.scenario.resolve_pois`, called per copy)."""
        sc, hg = self.scenario, self.scenario.heat
        team = self.team
        for e in copies:
            self.poi_xy[e], self.xi0[e] = resolve_pois(sc, rngs[e])
            l_max = hg.l_max if hg.l_max is not None else l_max_for_area(
                self.poi_xy[e], sc.area.lx, sc.area.ly)
            for i, g in enumerate((hg.k_r, hg.k_d, hg.k_sigma, hg.sigma_min, hg.sigma_max,
                                   l_max)):
                self.gains[e, i] = np.broadcast_to(np.asarray(g, float), (self.m,))
        team.reset()
        self.p[copies], self.v[copies], self.theta[copies] = team.p, team.v, team.theta
        self.xi[copies] = self.xi0[copies]
        self.control_points[copies] = bezier.hold(team.p)  # Algorithm 1, line 1
        self.steps[copies] = 0
        start = self.monitor.measure(team.p)
        for kd, d in start.items():
            self.violations[kd][copies] = np.count_nonzero(self.monitor.violated(kd, d))
            self.min_distance[kd][copies] = d.min()
        self.interventions[copies] = 0
        self.qp_failures[copies] = 0
        if self._mapped is not None:  # the episode's POIs, gains and weights
            m = self.m
            tail = self._mapped.z[:, m + 18 * self.n:]
            tail[copies, :2 * m] = self.poi_xy[copies].reshape(-1, 2 * m)
            tail[copies, 2 * m:8 * m] = self.gains[copies].transpose(0, 2, 1).reshape(-1, 6 * m)
            tail[copies, 8 * m:] = self.h_weights

    # ------------------------------------------------------------------ step
    def step(self, control_points: F) -> dict[str, object]:
        """Advance every copy one control period.

        Parameters
        ----------
        control_points : ndarray, shape (B, N, 4, 3)

        Returns
        -------
        dict
            ``cost`` (B,): integral of ``xi^T H xi`` over the period; ``min_distance``,
            ``violations``: per kind, (B,) of the period; ``interventions`` (B, N).
        """
        cp = np.array(control_points, dtype=float)
        if cp.shape != (self.B, self.n, 4, 3):
            raise ValueError(f"control_points: expected shape {(self.B, self.n, 4, 3)},"
                             f" got {cp.shape}")
        if self._mapped is not None:
            res, redo = self._period_compiled(cp)
            if redo.size:  # step by step in the batch, the undecided parts by DAQP
                redo = self._period(cp, redo, res)
        elif self.batch_ok:
            res, redo = self._period(cp)
        else:
            res, redo = self._empty(), np.arange(self.B)
        for e in redo:
            self._scalar_period(int(e), cp[e], res)
        self.scalar_periods += len(redo)
        self.batch_periods += self.B - len(redo)
        self.control_points = cp
        self.steps += 1
        for kd in self.monitor.kinds:
            self.violations[kd] += res["violations"][kd]
            np.minimum(self.min_distance[kd], res["min_distance"][kd],
                       out=self.min_distance[kd])
        self.interventions += res["interventions"]
        return res

    def _empty(self, K: int | None = None) -> dict[str, object]:
        kinds = self.monitor.kinds
        K = self.B if K is None else K
        return {"cost": np.zeros(K), "interventions": np.zeros((K, self.n), int),
                "min_distance": {kd: np.full(K, np.inf) for kd in kinds},
                "violations": {kd: np.zeros(K, int) for kd in kinds},
                "qp_failures": np.zeros(K, int)}

    def _period(self, cp: F, idx: NDArray[np.int64] | None = None,
                out: dict[str, object] | None = None,
                ) -> tuple[dict[str, object], NDArray[np.int64]] | NDArray[np.int64]:
        """The batch path (UAV teams); the copies it could not decide come back in ``redo``.

        Given ``idx`` (copies) and ``out`` (the period's results, B copies), only those
        copies are advanced, their parts without a certified exact solution decided by
        :class:`.coupled.CoupledFallback`, their results written into ``out``; returns the
        copies still undecided.
        """
        team, n_sub, dt = self.team, self.n_sub, self.dt
        sub = idx is not None
        sel = idx if sub else slice(None)
        p, v = self.p[sel].copy(), self.v[sel].copy()
        K = p.shape[0]
        pos = np.empty((2 * n_sub + 1, K, self.n, 2))
        ends = np.empty((n_sub, K, self.n, 3))
        pos[0] = p[..., :2]
        found = np.ones(K, bool)
        res = self._empty(K)
        # (1): p^d, p_dot^d, p_ddot^d of every physics step, (n_sub, 3, K, N, 3)
        refs = np.moveaxis(np.matmul(self._W.reshape(-1, 4), cp[sel]), 2, 0).reshape(
            n_sub, 3, K, self.n, 3)
        for k in range(n_sub):
            ref = refs[k]
            u = uav_tracking_law(p, v, ref[0], ref[1], ref[2], team.K1, team.K2)  # (27)
            if self.barriers is not None:  # (22)-(25)
                if sub:
                    u, ok, changed = filter_by_daqp(self.barriers, self._coupled, p, v, u)
                else:
                    u, ok, _, changed, _ = self.barriers.filter(p, v, u)
                found &= ok
                res["interventions"] += changed
            u = saturate(u, self._a_max)  # (25)
            p, v, mid = double_integrator(p, v, u, dt)  # (26)
            pos[2 * k + 1] = mid[..., :2]
            pos[2 * k + 2] = p[..., :2]
            ends[k] = p
        for kd, d in self.monitor.measure(ends).items():  # (n_sub, K, elements)
            res["min_distance"][kd] = d.min(axis=(0, 2))
            res["violations"][kd] = np.count_nonzero(self.monitor.violated(kd, d), axis=(0, 2))
        xi, cost = self._heats(self.xi[sel], pos, sel)
        res["cost"] = cost
        if not sub:
            # the copies left to the scalar path keep their state before the period
            self.p[found], self.v[found], self.xi[found] = p[found], v[found], xi[found]
            return res, np.flatnonzero(~found)
        done = idx[found]
        self.p[done], self.v[done], self.xi[done] = p[found], v[found], xi[found]
        self.coupled_periods += done.size
        out["cost"][done] = cost[found]
        out["interventions"][done] = res["interventions"][found]
        for kd in self.monitor.kinds:
            out["min_distance"][kd][done] = res["min_distance"][kd][found]
            out["violations"][kd][done] = res["violations"][kd][found]
        return idx[~found]

    def _period_compiled(self, cp: F) -> tuple[dict[str, object], NDArray[np.int64]]:
        """The batch path by the compiled period, all copies in one call."""
        B, m, n = self.B, self.m, self.n
        f = self._mapped
        z = f.z
        z[:, :m] = self.xi
        z[:, m:m + 3 * n] = self.p.reshape(B, -1)
        z[:, m + 3 * n:m + 6 * n] = self.v.reshape(B, -1)
        z[:, m + 6 * n:m + 18 * n] = cp.reshape(B, -1)
        f()
        out = f.out
        res = self._empty()
        res["cost"] = out[:, m].copy()
        o = m + 1 + 6 * n
        for kd in self.monitor.kinds:
            res["min_distance"][kd] = out[:, o].copy()
            res["violations"][kd] = np.rint(out[:, o + 1]).astype(int)
            o += 2
        found = np.ones(B, bool)
        if self.use_safety:
            found = out[:, o] > 0.5
            robots = self.scalar.safety.robots
            res["interventions"][:, robots] = np.rint(out[:, o + 2:o + 2 + len(robots)])
            self.compiled_solves += int(np.rint(out[found, o + 1]).sum())
        # the copies left to the scalar path keep their state before the period
        self.xi[found] = out[found, :m]
        self.p[found] = out[found, m + 1:m + 1 + 3 * n].reshape(-1, n, 3)
        self.v[found] = out[found, m + 1 + 3 * n:m + 1 + 6 * n].reshape(-1, n, 3)
        return res, np.flatnonzero(~found)

    def _heats(self, xi: F, pos: F, sel: slice | NDArray[np.int64] = slice(None),
               ) -> tuple[F, F]:
        """RK4 of the heats over the period at ``dt`` (stage positions: start, middle, end of
        each physics step), and the trapezoidal integral of ``xi^T H xi``.

        The geometry of (5)-(6) at every instant is computed once (distances, the rise
        term); each RK4 stage adds the heat-dependent spread (36) and decrement (6).
        """
        g = self.gains[sel]  # (B, 6, M): k_r, k_d, k_sigma, sigma_min, sigma_max, l_max
        diff = self.poi_xy[sel][None, :, :, None, :] - pos[:, :, None, :, :]  # (T, B, M, N, 2)
        l = np.sqrt(diff[..., 0] ** 2 + diff[..., 1] ** 2)  # l_ij
        l_bar = l.min(axis=-1)  # nearest robot
        rise = heat_rise(l_bar, g[:, 0], g[:, 5])  # (5), (T, B, M)
        l_bar_dec = l_bar if self.n > 1 else np.zeros_like(l_bar)  # footnote 1

        def rate_at(t: int):
            def f(x: F) -> F:
                sig = sigma(x, g[:, 2], g[:, 3], g[:, 4])  # (36)
                return rise[t] + heat_decrement(x, l[t], l_bar_dec[t], sig, g[:, 1])  # (4)
            return f

        hw = self.h_weights
        c_prev = np.sum(hw * xi**2, axis=-1)
        cost = np.zeros(xi.shape[0])
        for k in range(self.n_sub):
            stages = (rate_at(2 * k), rate_at(2 * k + 1), rate_at(2 * k + 2))
            xi = rk4_step(lambda x, s: stages[s](x), xi, self.dt)
            c = np.sum(hw * xi**2, axis=-1)
            cost += 0.5 * self.dt * (c_prev + c)  # trapezoid of xi^T H xi
            c_prev = c
        return xi, cost

    # ------------------------------------------------------------------ scalar path
    def _scalar_period(self, e: int, cp: F, res: dict[str, object]) -> None:
        """Copy e's period by the scalar world, from the state before the period."""
        w = self.scalar
        w.set_pois(self.poi_xy[e], self.xi0[e], self.gains[e])
        w.xi = self.xi[e].copy()
        w.team.p[:], w.team.v[:], w.team.theta[:] = self.p[e], self.v[e], self.theta[e]
        w.control_points = self.control_points[e].copy()
        w.steps = int(self.steps[e])
        w.t = w.steps * self.scenario.control_dt
        w.safety.reset()
        st = w.safety.stats
        st.violations = {kd: 0 for kd in self.monitor.kinds}
        st.min_distance = {kd: np.inf for kd in self.monitor.kinds}
        r = w.step(cp)
        self.p[e], self.v[e], self.theta[e] = w.team.p, w.team.v, w.team.theta
        self.xi[e] = w.xi
        res["cost"][e] = r.cost
        res["interventions"][e] = r.interventions
        res["qp_failures"][e] = r.qp_failures
        self.qp_failures[e] += r.qp_failures
        for kd in self.monitor.kinds:
            res["min_distance"][kd][e] = r.min_distance[kd]
            res["violations"][kd][e] = r.violations[kd]
