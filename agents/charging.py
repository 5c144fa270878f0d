"""The hand-over rule of a team with batteries: go home when low, charge until full.

With an ``energy:`` section whose ``handover.enabled`` is true, :class:`agents.base.TeamPolicy`
asks this rule before each agent's own policy. An agent whose energy falls below
``handover.low * capacity`` is *home-bound*: instead of its policy's action it gets a
curve to the nearest station's centre at its current altitude (from its current position
and velocity, C1-continuous as (18)-(19), at most ``return_speed`` on average, ending at
rest), and it stays home-bound, hovering on the pad, until its energy reaches
``handover.full * capacity``; then its own policy takes over again. The other agents'
policies see it where it is (at the station) and cover the POIs without it. The rule is
the simplest one that makes robots take turns; the energy row of the safety layer keeps
the guarantee whatever a policy (or this rule) asks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError

from heatmon_env.scenario_parts import NonNegative, Positive, _Strict

from .nmpc.config import located_error

__all__ = ["ChargingRule", "Handover", "charging_rule", "handover_settings"]

F = NDArray[np.float64]


class Handover(_Strict):
    """The policies' charging rule (the scenario's ``energy.handover``, which the world passes
    through unread): a robot whose energy falls below ``low * capacity`` flies to its
    nearest station and stays until ``full * capacity``; ``0 <= low < full <= 1``.
    ``enabled: false`` leaves the return to the energy row alone."""

    enabled: bool = True
    low: NonNegative = 0.35
    full: Positive = 0.95


def handover_settings(scenario: Any) -> Handover:
    """The scenario's ``energy.handover`` section, checked (a one-line ``ValueError`` naming
    the field, ``energy.handover.low: ...``)."""
    try:
        h = Handover.model_validate(dict(scenario.energy.handover))
    except ValidationError as err:
        raise ValueError(located_error(err, ("energy", "handover"))) from None
    if not h.full <= 1.0:
        raise ValueError(f"energy.handover.full: must be in (0, 1] (got {h.full})")
    if not h.low < h.full:
        raise ValueError(f"energy.handover.low: must be in [0, full {h.full}) (got {h.low})")
    return h


class ChargingRule:
    """Per agent, whether it is home-bound, and the action that takes it home.

    Parameters
    ----------
    env : HeatMonitoringEnv
        With batteries and ``energy.handover.enabled``.
    """

    def __init__(self, env: Any) -> None:
        base = env.unwrapped
        e = base.scenario.energy
        h = handover_settings(base.scenario)
        self.low, self.full = float(h.low), float(h.full)
        self.return_speed = float(e.return_speed)
        self.horizon = float(base.scenario.horizon)
        self.action_mode = base.action_mode
        self.home: dict[str, bool] = {a: False for a in base.possible_agents}

    def reset(self) -> None:
        for a in self.home:
            self.home[a] = False

    def action(self, agent: str, info: dict) -> NDArray[np.float32] | None:
        """The home-bound agent's action, or None when its own policy acts."""
        bat = _battery(info)
        frac = float(bat["fraction"])
        if not self.home[agent] and frac < self.low:
            self.home[agent] = True
        elif self.home[agent] and frac >= self.full:
            self.home[agent] = False
        if not self.home[agent]:
            return None
        p = np.asarray(info["position"], float)
        v = np.asarray(info["velocity"], float)
        st = np.asarray(bat["stations"], float)
        s = st[np.argmin(np.sum((st - p[:2]) ** 2, axis=1))]
        step = np.r_[s, p[2]] - p
        reach = self.return_speed * self.horizon
        dist = float(np.linalg.norm(step))
        if dist > reach:
            step *= reach / dist
        if self.action_mode == "velocity":
            return (step / self.horizon).astype(np.float32)
        cp = np.empty((4, 3))
        cp[0] = p
        cp[1] = p + v * self.horizon / 3.0  # (19)
        cp[2] = cp[3] = p + step  # at rest at the end of the horizon
        return cp.ravel().astype(np.float32)


def _battery(info: dict) -> dict:
    """The battery entries of either info view (``battery`` of the structured one,
    ``battery_<field>`` of the arrays one)."""
    if "battery" in info:
        return info["battery"]
    return {k: info[f"battery_{k}"] for k in ("fraction", "stations")}


def charging_rule(env: Any) -> ChargingRule | None:
    """The rule of ``env``'s scenario, or None without batteries or with it disabled."""
    sc = env.unwrapped.scenario
    if sc.energy is None or not handover_settings(sc).enabled:
        return None
    return ChargingRule(env)
