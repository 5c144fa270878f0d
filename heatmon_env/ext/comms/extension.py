"""What each agent knows: the network and the heat estimates, the env hooks of
``communication:``.

:class:`HeatMonitoringEnv` holds one :class:`Comms` (``env._comms``; the section always
exists). After every ``World.step`` its :meth:`Comms.after_period` runs (broadcast,
delivery, the agents' heat estimates); building the observations and ``infos`` the env asks
:meth:`Comms.tell` and :meth:`Comms.infos` for each agent's view. With the paper's
setting (``heat_map: ground_station`` over the ideal network,
:attr:`heatmon_env.ext.comms.schema.Communication.ideal`) none of that machinery runs: the
views are the world's, computed as before, plus the message ages of
:class:`heatmon_env.info.OtherAgentInfo` (a curve issued one period earlier, a position of
now) and a zero ``xi_error``.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..base import Extension
from .consensus import HeatEstimates, hermite_path
from .network import Network
from ...scenario import Scenario
from ...world import World

__all__ = ["EXTENSION", "Comms"]

log = logging.getLogger(__name__)

F = NDArray[np.float64]
_TAG = 0x6E6574  # mixes the network's seed sequence apart from any other use of the seed


class Comms(Extension):
    """The communication layer of one env (module docstring).

    Parameters
    ----------
    env : HeatMonitoringEnv
        Its scenario and world (read only).
    """

    section = "communication"

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        scenario: Scenario = env.scenario
        world: World = env.world
        c = scenario.communication
        self.config = c
        self.world = world
        self.consensus = c.heat_map == "consensus"
        self.active = self.consensus or not c.ideal  # False: the paper's setting, nothing runs
        self.n, self.m = world.n, world.m
        self.control_dt = float(scenario.control_dt)
        self.network = Network(c, list(scenario.agent_names), scenario.control_dt)
        max_age = c.max_age if c.max_age is not None else scenario.horizon
        self.estimates = HeatEstimates(
            self.n, self.m, scenario.n_substeps, scenario.physics_dt, scenario.control_dt,
            scenario.horizon, c.consensus_gain, c.others_model, max_age, c.max_delay + 1)
        self._seeds: np.random.SeedSequence | None = None
        if self.active:
            log.debug("communication layer on: %s", c)
        self._p0 = np.zeros((self.n, 3))
        self._v0 = np.zeros((self.n, 3))
        self._zeros = np.zeros(self.m)
        self._zeros.flags.writeable = False

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None) -> None:
        """Start an episode: empty links, deployment in every mailbox, estimates = xi_0.

        ``seed`` (the env's ``reset(seed=...)``) seeds the drops: the same seed, the same
        drops. Each reset draws a fresh child of the last seed's sequence (an unseeded
        first reset seeds it from the operating system).
        """
        if not self.active:
            return
        if seed is not None or self._seeds is None:
            self._seeds = np.random.SeedSequence(None if seed is None else [int(seed), _TAG])
        rng = np.random.default_rng(self._seeds.spawn(1)[0])
        w = self.world
        self.network.reset(rng, w.team.p, w.control_points)
        self.estimates.reset(w.xi0, w.poi_xy, w.heat_params)
        self._p0[:] = w.team.p
        self._v0[:] = w.team.v

    def after_period(self) -> None:
        """Messages of the period just done, then every agent's heat estimate."""
        if not self.active:
            return
        w, net = self.world, self.network
        step, t = w.steps, w.t
        p, v = w.team.p, w.team.v
        sent = net.broadcast(step, p, w.control_points)
        arrived = net.deliver(step)
        if self.consensus:
            est = self.estimates
            own = hermite_path(self._p0[:, :2], self._v0[:, :2], p[:, :2], v[:, :2], est.tau,
                               self.control_dt)
            usable = net.received | self.config.deployment_known  # the prior, if known
            est.propagate(step, t, own, net.latest, usable)
            for msg in sent:
                msg.xi = est.xi[msg.sender].copy()
            est.correct(step, arrived)
        self._p0[:] = p
        self._v0[:] = v

    # ------------------------------------------------------------------ views
    def tell(self, view: Any) -> None:
        """Each agent's news in place of the truth: the others' positions and control points
        of its latest messages and, with consensus, its own heat estimate."""
        if not self.active:
            return
        net = self.network
        for j in range(self.n):
            for r, msg in enumerate(net.latest[j]):
                if r != j:
                    view.known_p[j, r] = msg.position
                    view.known_cp[j, r] = msg.control_points
            if self.consensus:
                view.xi[j] = self.estimates.xi[j]

    def infos(self, infos: dict[str, dict[str, Any]], view: Any) -> None:
        """Add each agent's view to its ``infos`` entry (``xi``, ``xi_error``, ``others``)."""
        index = self.env._index
        w, dt = self.world, self.control_dt
        k = view.steps  # whole periods (of the step told): exact multiples of control_dt
        if not self.active:  # the world's view: others' curves issued one period ago
            issued, age = max(k - 1, 0), min(k, 1) * dt
            for info in infos.values():
                info["xi_error"] = self._zeros
                for o in info["others"].values():
                    o.update(issued_at=issued * dt, age=age, position_age=0.0)
            return
        names = self.network.names
        for ag, info in infos.items():
            j = index[ag]
            if self.consensus:
                xi = self.estimates.xi[j].copy()
                err = xi - w.xi
                xi.flags.writeable = False
                err.flags.writeable = False
                info["xi"], info["xi_error"] = xi, err
            else:
                info["xi_error"] = self._zeros
            info["others"] = {
                names[r]: {"position": msg.position.copy(),
                           "control_points": msg.control_points.copy(),
                           "issued_at": msg.issued_at, "age": (k - msg.issued_step) * dt,
                           "position_age": (k - msg.sent_step) * dt}
                for r, msg in enumerate(self.network.latest[j]) if r != j}


EXTENSION = Comms
