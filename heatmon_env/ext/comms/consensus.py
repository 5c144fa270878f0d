"""Each agent's own heat map, without a ground station: local integration and consensus.

Agent j keeps an estimate ``xi_hat_j`` (M,) of the POI heats. Over each control period
``[t - Delta t, t]`` it

1. integrates (4)-(6), (36) with RK4 at the physics step ``dt`` -- :func:`heat.heat_rate`
   stepped by :func:`heat.rk4_step`, the reference implementation of the world's heats --
   from what it knows of the robots' planar positions: its own (the cubic Hermite
   interpolant of its measured position and velocity at both ends of the period) and each
   other robot r it has news of, no older than ``max_age``, on the last curve received
   from r at that curve's age (or at r's last reported position); before any message the
   news is the deployment, r's hold curve at its start issued at t = 0 (unless
   ``deployment_known`` is false). A robot it has no news
   of is absent from the sums and the minimum of (4)-(6) (placed at infinite distance),
   while N stays the team's size (footnote 1 is about the team, not about what an agent
   knows);
2. corrects the result with the messages that arrived (:func:`consensus_update`), the
   first-order dynamic average consensus of the paper's [48], as the paper proposes after
   [33]::

       xi_hat_j(t) <- xi_hat_j(t) + kappa Delta t sum_{k in R_j(t)} (xi_hat_k(s_k) - xi_hat_j(s_k))

   with R_j(t) the senders whose heat messages reached j at t, s_k their send time and
   ``xi_hat_j(s_k)`` j's own estimate at that time (before its correction), so a delayed
   message is compared with j's estimate of the same instant.

With a complete graph, no delay and no drop every agent knows every curve, integrates the
same equations as the ground station and the consensus only removes the differences
left by the position interpolation (``tests/test_consensus.py`` bounds the error). The
module docstring of :mod:`heatmon_env.scenario_comms` and ``docs/model.md`` give the
options and the stability bound of the gain.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ... import bezier
from ...heat import heat_rate, rk4_step
from .network import Message

__all__ = ["HeatEstimates", "consensus_update", "hermite_path", "known_paths"]

F = NDArray[np.float64]


def hermite_path(p0: F, v0: F, p1: F, v1: F, tau: F, period: float) -> F:
    """Cubic Hermite interpolant of each robot's path over one period.

    Parameters
    ----------
    p0, v0, p1, v1 : ndarray, shape (N, d)
        Positions and velocities at the start and the end of the period.
    tau : ndarray, shape (Q,)
        Instants in ``[0, period]`` from the period's start.
    period : float

    Returns
    -------
    ndarray, shape (Q, N, d)
    """
    s = (np.asarray(tau, float) / period)[:, None, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * p0 + h10 * period * v0 + h01 * p1 + h11 * period * v1


def known_paths(box: list[Message], usable: NDArray[np.bool_], own: int, own_path: F,
                times: F, t_end: float, horizon: float, model: str, max_age: float) -> F:
    """The planar positions agent ``own`` assigns to every robot at ``times``.

    Parameters
    ----------
    box : list of Message
        Its mailbox: the newest message of each sender.
    usable : ndarray of bool, shape (N,)
        Which entries it may use: those a message of the sender filled, and the deployment
        prior (starts, hold curves issued at t = 0) when it is known.
    own : int
        Its index; its row is ``own_path``.
    own_path : ndarray, shape (Q, 2)
        Its own positions at ``times``.
    times : ndarray, shape (Q,)
        Absolute instants [s].
    t_end : float
        End of the period; news older than ``max_age`` then is ignored.
    horizon : float
        T_f; a curve is held at its end point past it.
    model : {"curve", "position"}
        How another robot is placed.
    max_age : float
        [s].

    Returns
    -------
    ndarray, shape (Q, N, 2)
        ``inf`` for the robots it has no news of.
    """
    out = np.full((len(times), len(box), 2), np.inf)
    out[:, own] = own_path
    for r, msg in enumerate(box):
        if r == own or not usable[r]:
            continue
        if model == "curve" and t_end - msg.issued_at <= max_age + 1e-9:
            age = np.clip(times - msg.issued_at, 0.0, horizon)
            out[:, r] = bezier.position(msg.control_points[:, :2], age, horizon)
        elif model == "position" and t_end - msg.sent_at <= max_age + 1e-9:
            out[:, r] = msg.position[:2]
    return out


def consensus_update(xi_hat: F, received: F, own_then: F, eps: float) -> F:
    """One agent's consensus correction (the paper's [48], as in [33]).

    Parameters
    ----------
    xi_hat : ndarray, shape (M,)
        Its estimate now, after the local integration.
    received : ndarray, shape (K, M)
        The estimates of the K messages that arrived now, each at its send time.
    own_then : ndarray, shape (K, M)
        Its own estimate at each message's send time (before that period's correction).
    eps : float
        ``kappa Delta t``.

    Returns
    -------
    ndarray, shape (M,)
        ``xi_hat + eps sum_k (received_k - own_then_k)``.
    """
    return xi_hat + eps * np.sum(received - own_then, axis=0)


class HeatEstimates:
    """The N agents' estimates of the M heats and their history (module docstring).

    Parameters
    ----------
    n, m : int
        Agents and POIs.
    n_sub : int
        Physics steps per control period.
    dt, control_dt, horizon : float
        Physics step, control period, T_f [s].
    gain : float
        ``kappa`` [1/s].
    others_model : {"curve", "position"}
    max_age : float
        [s].
    history : int
        Periods of own estimates kept for delayed messages (largest delay + 1).
    """

    def __init__(self, n: int, m: int, n_sub: int, dt: float, control_dt: float,
                 horizon: float, gain: float, others_model: str, max_age: float,
                 history: int) -> None:
        self.n, self.m, self.n_sub, self.dt = n, m, n_sub, dt
        self.control_dt, self.horizon = control_dt, horizon
        self.eps = gain * control_dt
        self.others_model, self.max_age = others_model, max_age
        self.tau = np.arange(2 * n_sub + 1) * dt / 2.0  # RK4 stage instants in a period
        self.xi = np.zeros((n, m))
        self._hist = np.zeros((history, n, m))
        self._poi = np.zeros((m, 2))
        self._gains: dict[str, F] = {}

    def reset(self, xi0: F, poi_xy: F, gains: dict[str, F]) -> None:
        """Every agent starts from the initial map (known at deployment)."""
        self.xi = np.tile(np.asarray(xi0, float), (self.n, 1))
        self._hist[:] = self.xi
        self._poi = np.asarray(poi_xy, float).copy()
        self._gains = {k: np.asarray(v, float).copy() for k, v in gains.items()}

    def set_pois(self, poi_xy: F, restart: NDArray[np.bool_], xi: F) -> None:
        """The POIs moved to ``poi_xy``; the slots ``restart`` (a POI appeared or left)
        start again from ``xi`` in every agent's estimate and history."""
        self._poi = np.asarray(poi_xy, float).copy()
        if restart.any():
            self.xi[:, restart] = xi[restart]
            self._hist[:, :, restart] = xi[restart]

    def integrate(self, xi: F, paths: F) -> F:
        """RK4 of (4)-(6) over one period from the planar positions ``paths``.

        Parameters
        ----------
        xi : ndarray, shape (M,)
        paths : ndarray, shape (2 n_sub + 1, N, 2)
            Positions at the start, middle and end of each physics step (``inf``: unknown).
        """
        poi, g = self._poi, self._gains
        for k in range(self.n_sub):
            def f(x: F, stage: int, k: int = k) -> F:
                return heat_rate(x, poi, paths[2 * k + stage], **g)

            xi = rk4_step(f, xi, self.dt)
        return xi

    def propagate(self, step: int, t_end: float, own_path: F, boxes: list[list[Message]],
                  usable: NDArray[np.bool_]) -> None:
        """Step 1 of the module docstring for every agent, then remember the result.

        Parameters
        ----------
        step : int
            The period just done.
        t_end : float
            Its end [s].
        own_path : ndarray, shape (2 n_sub + 1, N, 2)
            Every agent's own positions on the stage grid.
        boxes : list of list of Message
            Every agent's mailbox; ``usable[j]`` tells which entries it may use.
        """
        times = t_end - self.control_dt + self.tau
        for j in range(self.n):
            paths = known_paths(boxes[j], usable[j], j, own_path[:, j], times, t_end,
                                self.horizon, self.others_model, self.max_age)
            self.xi[j] = self.integrate(self.xi[j], paths)
        self._hist[step % len(self._hist)] = self.xi

    def correct(self, step: int, arrived: list[tuple[int, Message]]) -> None:
        """Step 2: the consensus correction of every agent with its arrivals."""
        by_receiver: dict[int, list[Message]] = {}
        for j, msg in arrived:
            if msg.xi is not None:
                by_receiver.setdefault(j, []).append(msg)
        h = len(self._hist)
        for j, msgs in by_receiver.items():
            if any(step - msg.sent_step >= h for msg in msgs):
                raise RuntimeError("a heat message older than the estimate history arrived")
            theirs = np.stack([msg.xi for msg in msgs])
            mine = np.stack([self._hist[msg.sent_step % h, j] for msg in msgs])
            self.xi[j] = consensus_update(self.xi[j], theirs, mine, self.eps)
