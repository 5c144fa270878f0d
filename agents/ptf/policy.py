"""The PTF policy: gradient ascent on a potential of Gaussian RBFs with time-varying rewards."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from heatmon_env.info import AgentInfo
from heatmon_env.info_arrays import others_array

from ..base import Policy, SolverStats, register_policy
from ..deadlock import DeadlockMonitor, monitor_for, planned_heading, planned_speed
from ..validation import validate_options
from .config import PTFConfig

if TYPE_CHECKING:  # pragma: no cover
    from heatmon_env.parallel import HeatMonitoringEnv

__all__ = ["PTFPolicy", "reward_rate"]

F = NDArray[np.float64]


def reward_rate(c: PTFConfig, cov: NDArray[np.float64]) -> tuple[Any, Any]:
    """The reward dynamics w' = a - b w of the PTF at coverage ``cov`` (any shape): its
    ``(a, b)``, for the ``linear`` or the ``saturating`` rise."""
    if c.rise == "linear":
        return c.alpha * (1 - cov) + c.beta * cov * c.w_min, c.beta * cov
    return (c.alpha * (1 - cov) * c.w_max + c.beta * cov * c.w_min,
            c.alpha * (1 - cov) + c.beta * cov)


@register_policy("ptf")
class PTFPolicy(Policy):
    """Gradient ascent on a potential of Gaussian RBFs with time-varying rewards (PTF).

    A reconstruction from the description in Sec. VII of Pagano et al.: the equations
    of the original (the paper's reference [16]) are not at hand, so this follows
    SPEC "The PTF baseline" and keeps every constant configurable.

    ## Model
    Each agent keeps one reward ``w_i`` per POI and the potential

        Phi(p, t) = sum_i w_i(t) exp(-||Pi p - mu_i||^2 / (2 s_i^2))
                    - k_rep sum_r exp(-||Pi p - Pi p_r||^2 / (2 s_rep^2)),

    one Gaussian RBF per POI, plus a repulsion from the other robots ``r`` (an addition
    for teams, absent with one robot; ``repulsion=0`` removes it). With ``c_i`` = 1
    while some robot is within the coverage radius rho of POI i and 0 otherwise
    (``visit="hard"``; ``visit="soft"`` uses ``c_i = exp(-l_i^2 / (2 rho^2))``):

        rise="linear"      w_i' = alpha (1 - c_i)               + beta c_i (w_min - w_i)
        rise="saturating"  w_i' = alpha (1 - c_i)(w_max - w_i)  + beta c_i (w_min - w_i)

    i.e. rewards rise while a POI is not visited and fall towards ``w_min`` while it is,
    integrated exactly over each control period. The default linear rise (the reward
    of a POI grows with the time since its last visit) is what keeps distant POIs in
    play: with a ceiling, the exponential tails of the RBFs let the robot cycle among
    the nearest POIs forever. Being greedy, PTF may still leave a distant POI unvisited
    for long in a large area; a larger ``width`` or a more negative ``w_min`` helps.
    With ``rewards="heat"`` the ground station's heats are
    the rewards: ``w_i = heat_scale max(xi_i, 0)``, or ``w_max max(xi_i, 0) / max_l
    xi_l`` (normalised heats) when ``heat_scale`` is None.

    ## Actions
    ``action_mode = "velocity"``: the planar command is the steepest ascent of Phi
    (the steepest descent of the potential energy -Phi), ``v_xy = k grad Phi``, with its
    *norm* saturated at ``v_max`` (the paper saturates the norm, not the components,
    and calls its limit more permissive than the NMPC's per-axis one: by default
    ``v_max = sqrt(2) v_xy_max``, the NMPC's largest planar speed, and a tighter cap is
    refused unless ``allow_tight_cap=True``); ``v_z = k_z (z_ref - z)``, clipped at the robot's
    ``v_z_max``, holds the start height (0 for a UGV). The env turns the command into a
    straight curve; the same tracker and safety layer as every policy apply.

    ## Cost
    None explicitly: the field draws the robot to POIs of high reward, and a visit
    drains the reward of the POI, so the robot moves on. Each agent runs its own field
    on what it observes (``info["position"]``, the others' positions, ``info["xi"]``,
    ``info["poi_xy"]``, ``info["t"]``); as all see the same positions, their rewards agree.

    ## Episode handling
    ``reset`` reads rho, ``v_max`` and the start height through ``env.unwrapped`` (so
    the policy works behind PettingZoo wrappers); rewards start at ``w0`` on the first
    ``act`` and advance by the elapsed ``info["t"]``. ``stats()`` gives the number of
    steps, the fraction with a saturated speed and the final rewards.

    ## Arguments
    Every option is validated by :class:`agents.ptf.PTFConfig`: a bad value raises
    ``ValueError`` naming the field and its allowed range (NaN and inf are refused).

    config : PTFConfig, optional
        A whole set of options; keyword arguments override its fields.
    k : float, default 100.0
        Gain of the velocity command [m^2/s per unit reward]. With the default narrow
        RBFs and a large gain the command is saturated most of the time (V is then set
        by ``v_max``); the Sec. VII campaign tunes it (``scripts/tune_ptf.py``).
    width : float or list of M floats, default 0.5
        RBF standard deviations s_i [m]. Two POIs closer than about ``2 s`` merge into
        one peak between them, which may lie outside rho of both: keep s below half
        the smallest POI spacing.
    rise : {"linear", "saturating"}, default "linear"
    alpha : float, default 0.05
        Reward rise rate while unvisited [1/s] (linear: reward per second).
    beta : float, default 0.5
        Reward fall rate while visited [1/s].
    w_max : float, default 1.0
        Ceiling of the saturating rise; scale of the normalised heats; initial reward.
    w_min : float, default -0.3
        Level the rewards fall to while visited. Negative (the default): a POI just
        visited repels for a while, which pushes the robot out of clusters of nearby
        POIs; 0 gives the plain "clipped at 0" form of SPEC.
    w0 : float, "heat" or None, default None
        Initial rewards: ``w_max`` (None), a value, or the normalised initial heats.
    visit : {"hard", "soft"}, default "hard"
    rewards : {"internal", "heat"}, default "internal"
    heat_scale : float or None, default None
        Scale of the heats as rewards (None: normalised to ``w_max``).
    radius : float or None, default None
        Coverage radius rho [m]; the scenario's ``coverage_radius`` when None.
    v_max : float or None, default None
        Cap on the norm of the planar command [m/s]; when None the NMPC's largest planar
        speed, ``sqrt(2) v_xy_max`` for a UAV (UGV: its ``v_max``). A smaller value
        raises ``ValueError`` at ``reset`` unless ``allow_tight_cap``.
    allow_tight_cap : bool, default False
        Allow a cap below the NMPC's largest planar speed (to reproduce the earlier
        variant, ``v_max = 0.6`` with ``beta = 4``).
    k_z : float, default 1.0
        Height-hold gain [1/s].
    z_ref : float or None, default None
        Height to hold; the start height when None.
    repulsion : float, default 0.5
        k_rep, weight of the repulsion from the other robots (0: none).
    repulsion_width : float, default 0.5
        s_rep [m].
    deadlock : agents.deadlock.DeadlockConfig, mapping or bool, default escape
        Stall detection and escape (:mod:`agents.deadlock`): during an escape with a
        detour target the command heads for the target at the cap; otherwise the field's
        rewards are scaled by the escape's POI weights. ``True``: escape, ``False``: off.
    """

    action_mode = "velocity"

    def __init__(self, config: PTFConfig | None = None, **options: Any) -> None:
        base = config.model_dump() if config is not None else {}
        self.config = validate_options(PTFConfig, "PTFPolicy", {**base, **options})
        self.width = np.asarray(self.config.width, float)
        self.w: F | None = None
        self._active: np.ndarray | None = None  # the POI mask of the last act (events)
        self._t_last: float | None = None
        self.radius = 0.0
        self.v_max = 0.0
        self.v_z_max = 0.0
        self.z_ref = 0.0
        self._saturated = 0
        self._steps = 0
        self._monitor: DeadlockMonitor | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, env: HeatMonitoringEnv, agent: str, seed: int | None = None) -> None:
        super().reset(env, agent, seed)
        base = env.unwrapped
        team = base.world.team
        j = base.possible_agents.index(agent)
        self._horizon = float(base.scenario.horizon)
        c = self.config
        self.radius = base.scenario.coverage_radius if c.radius is None else c.radius
        # a robot whose NMPC bounds each component (3 axes) reaches sqrt(2) v_xy_max in the plane
        self.v_max = c.cap(float(team.v_xy_max[j]), uav=team.plants[j].axes == 3)
        self.v_z_max = float(team.speed_box[j, 2])
        self.z_ref = float(team.p[j, 2]) if c.z_ref is None else c.z_ref
        if self.width.ndim == 1 and self.width.size != base.n_pois:
            raise ValueError(f"width: needs one value per POI ({base.n_pois}), got"
                             f" {self.width.size}")
        self.w = None
        self._active = None
        self._t_last = None
        self._saturated = 0
        self._steps = 0
        self._h = base.world.h_weights.copy()
        self._monitor = monitor_for(c.deadlock, env)

    # ------------------------------------------------------------------ field
    def _heat_rewards(self, xi: F) -> F:
        c = self.config
        xp = np.maximum(np.asarray(xi, float), 0.0)
        if c.heat_scale is not None:
            return xp * c.heat_scale
        top = float(np.max(xp)) if xp.size else 0.0
        return c.w_max * xp / top if top > 0 else np.zeros_like(xp)

    def _initial_rewards(self, xi: F, m: int) -> F:
        c = self.config
        if c.w0 == "heat":
            return self._heat_rewards(xi)
        return np.full(m, c.w_max if c.w0 is None else float(c.w0))

    def update_rewards(self, t: float, robots_xy: F, poi_xy: F, xi: F) -> F:
        """Advance the rewards to time ``t`` given all robots' planar positions (R, 2)."""
        c = self.config
        m = poi_xy.shape[0]
        if c.rewards == "heat":
            self.w = self._heat_rewards(xi)
            self._t_last = t
            return self.w
        if self.w is None:
            self.w = self._initial_rewards(xi, m)
            self._t_last = t
        dt = max(0.0, t - self._t_last)
        self._t_last = t
        if dt > 0:
            d2 = np.sum((robots_xy[:, None, :] - poi_xy[None, :, :]) ** 2, axis=-1)
            l2 = np.min(d2, axis=0)
            if c.visit == "hard":
                cov = (l2 <= self.radius**2).astype(float)
            else:
                cov = np.exp(-l2 / (2 * max(self.radius, 1e-9) ** 2))
            # w' = a - b w with the coverage held over the period, integrated exactly
            a, b = reward_rate(c, cov)
            pos = b > 0
            w_inf = np.where(pos, a / np.where(pos, b, 1.0), 0.0)
            self.w = np.where(pos, w_inf + (self.w - w_inf) * np.exp(-b * dt), self.w + a * dt)
        return self.w

    def potential(self, xy: F, poi_xy: F, others_xy: F | None = None,
                  weights: F | None = None) -> tuple[float, F]:
        """``Phi`` and ``grad Phi`` at the planar point ``xy`` with the current rewards
        (each scaled by ``weights`` when given)."""
        c = self.config
        s = np.broadcast_to(self.width, (poi_xy.shape[0],))
        d = xy[None, :] - poi_xy  # (M, 2)
        w = self.w if weights is None else self.w * weights
        if self._active is not None:  # POI events: absent POIs pull nothing
            w = w * self._active
        g = w * np.exp(-np.sum(d * d, axis=1) / (2 * s**2))
        phi = float(np.sum(g))
        grad = -np.sum((g / s**2)[:, None] * d, axis=0)
        if others_xy is not None and len(others_xy) and c.repulsion > 0:
            e = xy[None, :] - others_xy
            sr = c.repulsion_width
            r = c.repulsion * np.exp(-np.sum(e * e, axis=1) / (2 * sr**2))
            phi -= float(np.sum(r))
            grad += np.sum((r / sr**2)[:, None] * e, axis=0)
        return phi, grad

    # ------------------------------------------------------------------ act
    def act(self, observation: np.ndarray, info: AgentInfo) -> np.ndarray:
        p = np.asarray(info["position"], float)
        poi_xy = np.asarray(info["poi_xy"], float)
        others_xy = others_array(info, "position")[:, :2]  # either info view
        robots_xy = np.vstack([p[None, :2], others_xy])
        active = info.get("poi_active")  # POI events: absent slots pull nothing
        self._active = None if active is None else np.asarray(active, bool)
        self.update_rewards(float(info["t"]), robots_xy, poi_xy, info["xi"])
        if self._active is not None and not self._active.all():  # a POI appears fresh
            self.w = np.where(self._active, self.w,
                              self._initial_rewards(np.asarray(info["xi"], float), len(self.w)))
        v_xy, weights = self._escape(info, p, poi_xy)
        if v_xy is None:
            _, grad = self.potential(p[:2], poi_xy, others_xy, weights)
            v_xy = self.config.k * grad
        speed = float(np.linalg.norm(v_xy))
        if speed > self.v_max:  # saturate the norm, not the components
            v_xy *= self.v_max / speed
            self._saturated += 1
        self._steps += 1
        v_z = float(np.clip(self.config.k_z * (self.z_ref - p[2]), -self.v_z_max,
                            self.v_z_max))
        return np.array([v_xy[0], v_xy[1], v_z])

    def _escape(self, info: AgentInfo, p: F, poi_xy: F) -> tuple[F | None, F | None]:
        """The deadlock escape (:mod:`agents.deadlock`): a command, or the POI weights.

        During an escape with a detour target the field is the target's RBF alone,
        followed at the cap (its steepest-ascent direction, which reaches beyond the
        RBF's width); otherwise the field's rewards are scaled by the monitor's weights
        (all 1 outside an escape). The rewards themselves are unchanged.
        """
        if self._monitor is None or self.w is None:
            return None, None
        xi = np.asarray(info["xi"], float)
        # H's weights for the stall's cost; unit ones for a POI set other than the scenario's
        h = self._h if self._h.shape == xi.shape else np.ones(xi.shape)
        weights = self._monitor.update(float(info["t"]), p, info["velocity"], xi,
                                       h, priority=self.w if self._active is None else
                                       np.where(self._active, self.w, -np.inf), poi_xy=poi_xy,
                                       intent=planned_speed(info, self._horizon),
                                       heading=planned_heading(info), drive=self.w if
                                       self._active is None else self.w * self._active)
        g = self._monitor.target
        if g is None:
            return None, weights if self._monitor.escaping else None
        d = poi_xy[g] - p[:2]
        n = float(np.linalg.norm(d))
        return (d * (self.v_max / n) if n > 0 else np.zeros(2)), None

    def stats(self) -> SolverStats:
        """Steps; in ``extra`` the fraction of them with a saturated speed, final rewards and
        the deadlock monitor's counts (``deadlock``)."""
        return SolverStats(steps=self._steps, extra={
            "saturated_fraction": self._saturated / self._steps if self._steps else 0.0,
            "v_cap": self.v_max,
            "rewards": [] if self.w is None else self.w.tolist(),
            "deadlock": None if self._monitor is None else self._monitor.stats.as_dict(),
            "deadlock_detections": 0 if self._monitor is None else self._monitor.stats.detections})
