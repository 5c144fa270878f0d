"""The PTF over arrays: every agent of every copy of a batched env in one numpy call.

:class:`BatchPTF` is :class:`agents.ptf.PTFPolicy` for the ``(B, N)`` agents of the
copies of a :class:`heatmon_env.vector.BatchHeatMonitoringEnv`: the same rewards, field
and saturation, evaluated in the same order (sums over the POIs and the other robots
are accumulated one term after the other, as numpy reduces the per-agent arrays), so
its commands equal the per-agent policy's (``tests/test_ptf_batch.py``). What it does
not batch it refuses at construction: POIs that come and go (the batched env has none).
Stalls are detected in the batch; a copy with a detection is to be run again by the
per-agent policy (:meth:`BatchPTF.rerun`), so the escape is never batched.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..base import SolverStats
from ..deadlock_batch import BatchStallDetector, batchable
from ..validation import validate_options
from .config import PTFConfig
from .policy import reward_rate

if TYPE_CHECKING:  # pragma: no cover
    from heatmon_env.vector import BatchHeatMonitoringEnv

__all__ = ["BatchPTF"]

F = NDArray[np.float64]


class BatchPTF:
    """The PTF of every agent of B copies (module docstring).

    Parameters
    ----------
    config : PTFConfig, optional
        A whole set of options; keyword arguments override its fields (as for
        :class:`agents.ptf.PTFPolicy`).

    Raises
    ------
    ValueError
        A bad option (as ``PTFPolicy``).
    """

    action_mode = "velocity"

    def __init__(self, config: PTFConfig | None = None, **options: Any) -> None:
        base = config.model_dump() if config is not None else {}
        self.config = validate_options(PTFConfig, "BatchPTF", {**base, **options})
        if not batchable(self.config.deadlock):
            raise ValueError(f"deadlock.mode: the batched PTF does not run mode"
                             f" {self.config.deadlock.mode!r}")
        self.width = np.asarray(self.config.width, float)
        self.w: F | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, env: BatchHeatMonitoringEnv) -> None:
        """Read rho, the caps and start heights from the batched env (all copies reset)."""
        sc, world = env.scenario, env.world
        team, c = world.team, self.config
        self.B, self.N, self.M = world.B, world.n, world.m
        self.radius = sc.coverage_radius if c.radius is None else c.radius
        self.v_max = np.array([c.cap(float(team.v_xy_max[j]), uav=bool(team.is_uav[j]))
                               for j in range(self.N)])
        self.v_z_max = np.where(team.is_uav, team.v_z_max, 0.0).astype(float)
        self.z_ref = (team.p[:, 2].astype(float).copy() if c.z_ref is None
                      else np.full(self.N, float(c.z_ref)))
        if self.width.ndim == 1 and self.width.size != self.M:
            raise ValueError(f"width: needs one value per POI ({self.M}), got {self.width.size}")
        self._s2 = np.broadcast_to(self.width, (self.M,)) ** 2
        self._horizon = float(sc.horizon)
        self._h = world.h_weights.copy()
        # agent j's robots: itself first, then the others in scenario order (PTFPolicy's)
        self._order = np.array([[j] + [r for r in range(self.N) if r != j]
                                for j in range(self.N)])
        self.w = None
        self._t_last: float | None = None
        self.saturated = np.zeros((self.B, self.N), np.int64)
        self.steps = np.zeros((self.B, self.N), np.int64)
        self.detector = BatchStallDetector(c.deadlock, (self.B, self.N))

    # ------------------------------------------------------------------ field
    def _heat_rewards(self, xi: F) -> F:
        """(B, N, M) rewards from the heats (B, M)."""
        c = self.config
        xp = np.maximum(xi, 0.0)
        if c.heat_scale is not None:
            w = xp * c.heat_scale
        else:
            top = np.max(xp, axis=-1, keepdims=True) if self.M else np.zeros((self.B, 1))
            w = np.where(top > 0, c.w_max * xp / np.where(top > 0, top, 1.0), 0.0)
        return np.broadcast_to(w[:, None, :], (self.B, self.N, self.M)).copy()

    def update_rewards(self, t: float, p: F, poi_xy: F, xi: F) -> F:
        """Advance every agent's rewards to time ``t``; ``p`` (B, N, 3). (B, N, M)."""
        c = self.config
        if c.rewards == "heat":
            self.w = self._heat_rewards(xi)
            self._t_last = t
            return self.w
        if self.w is None:
            self.w = (self._heat_rewards(xi) if c.w0 == "heat" else
                      np.full((self.B, self.N, self.M), c.w_max if c.w0 is None else float(c.w0)))
            self._t_last = t
        dt = max(0.0, t - self._t_last)
        self._t_last = t
        if dt > 0:
            d = p[:, :, None, :2] - poi_xy[:, None, :, :]  # (B, R, M, 2)
            d2 = np.sum(d**2, axis=-1)
            l2 = np.min(d2, axis=1)  # (B, M): the nearest robot, the same for every agent
            if c.visit == "hard":
                cov = (l2 <= self.radius**2).astype(float)
            else:
                cov = np.exp(-l2 / (2 * max(self.radius, 1e-9) ** 2))
            cov = cov[:, None, :]
            a, b = np.broadcast_arrays(*reward_rate(c, cov))
            pos = b > 0
            w_inf = np.where(pos, a / np.where(pos, b, 1.0), 0.0)
            self.w = np.where(pos, w_inf + (self.w - w_inf) * np.exp(-b * dt), self.w + a * dt)
        return self.w

    def gradient(self, p: F, poi_xy: F) -> F:
        """``grad Phi`` of every agent at its own planar position, (B, N, 2)."""
        c = self.config
        d = p[:, :, None, :2] - poi_xy[:, None, :, :]  # (B, N, M, 2)
        g = self.w * np.exp(-np.sum(d * d, axis=-1) / (2 * self._s2))
        terms = (g / self._s2)[..., None] * d
        acc = terms[:, :, 0]
        for i in range(1, self.M):  # one term after the other, as the per-agent sum
            acc = acc + terms[:, :, i]
        grad = -acc
        if self.N > 1 and c.repulsion > 0:
            sr = c.repulsion_width
            xy = p[..., :2]
            others = xy[:, self._order[:, 1:]]  # (B, N, N - 1, 2)
            e = xy[:, :, None, :] - others
            r = c.repulsion * np.exp(-np.sum(e * e, axis=-1) / (2 * sr**2))
            rt = (r / sr**2)[..., None] * e
            acc = rt[:, :, 0]
            for k in range(1, self.N - 1):
                acc = acc + rt[:, :, k]
            grad = grad + acc
        return grad

    # ------------------------------------------------------------------ act
    def act(self, t: float, p: F, v: F, xi: F, poi_xy: F, control_points: F) -> F:
        """The commands ``(v_x, v_y, v_z)`` of every agent, (B, N, 3).

        Parameters
        ----------
        t : float
            The copies' common time [s] (``info["t"]``).
        p, v : ndarray, shape (B, N, 3)
            Positions and velocities.
        xi : ndarray, shape (B, M)
        poi_xy : ndarray, shape (B, M, 2)
        control_points : ndarray, shape (B, N, 4, 3)
            Every robot's last issued curve (for the stall detector's intent).
        """
        c = self.config
        t = float(t)
        self.update_rewards(t, p, poi_xy, xi)
        if c.deadlock.mode != "off":
            speed = np.hypot(v[..., 0], v[..., 1])
            cost = np.vecdot(np.broadcast_to(self._h, xi.shape), xi * xi)[:, None]
            dc = control_points[:, :, 3, :2] - control_points[:, :, 0, :2]
            intent = np.hypot(dc[..., 0], dc[..., 1]) / self._horizon
            self.detector.update(t, speed, np.broadcast_to(cost, speed.shape), intent)
        v_xy = c.k * self.gradient(p, poi_xy)
        speed = np.sqrt(np.vecdot(v_xy, v_xy))  # as np.linalg.norm of one vector
        sat = speed > self.v_max
        v_xy = np.where(sat[..., None], v_xy * (self.v_max / np.where(sat, speed, 1.0))[..., None],
                        v_xy)
        self.saturated += sat
        self.steps += 1
        v_z = np.clip(c.k_z * (self.z_ref - p[..., 2]), -self.v_z_max, self.v_z_max)
        return np.concatenate([v_xy, v_z[..., None]], axis=-1)

    def rerun(self, copy: int) -> bool:
        """Whether copy ``copy`` had a stall detection, so that its run is to be made again
        by :class:`agents.ptf.PTFPolicy` (whose escape and detection rule the batch does not
        model)."""
        return self.config.deadlock.mode != "off" and self.detector.detected(copy)

    def stats(self, copy: int) -> list[SolverStats]:
        """Copy ``copy``'s :meth:`PTFPolicy.stats` of each agent, scenario order."""
        out = []
        for j in range(self.N):
            steps = int(self.steps[copy, j])
            det = self.detector.stats((copy, j))
            out.append(SolverStats(steps=steps, extra={
                "saturated_fraction": int(self.saturated[copy, j]) / steps if steps else 0.0,
                "v_cap": float(self.v_max[j]),
                "rewards": [] if self.w is None else self.w[copy, j].tolist(),
                "deadlock": det, "deadlock_detections": det["detections"]}))
        return out
