"""The map from a normalised action in ``[-1, 1]^k`` to one agent's env action.

Shared by training (:mod:`agents.rl.train`) and the deployed controller
(:mod:`agents.learned`), so both read the same action the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from heatmon_env import bezier

if TYPE_CHECKING:  # pragma: no cover
    from heatmon_env.parallel import HeatMonitoringEnv

__all__ = ["ACTION_MODES", "ActionMap"]

ACTION_MODES = ("velocity", "bezier")


class ActionMap:
    """Map a normalised action ``a`` in ``[-1, 1]^k`` to one agent's env action.

    ``mode="velocity"`` (k = 3): ``v = a * v_lim`` with ``v_lim = (v_xy_max, v_xy_max,
    v_z_max)`` (a UGV has ``v_z_max = 0``); the env turns it into the straight curve from
    the current position.

    ``mode="bezier"`` (k = 6): the cubic reference keeps continuity with the current state,
    ``c_0 = p`` (18), ``c_1 = p + (T_f / 3) v`` (19), and its last two control points are
    offsets from ``p`` bounded by the distance the robot can cover in ``T_f``:
    ``c_2 = p + a[:3] * v_lim T_f``, ``c_3 = p + a[3:] * v_lim T_f``. The env clips the
    points to the area.

    Parameters
    ----------
    mode : {"velocity", "bezier"}
    v_lim : array_like, shape (3,)
        Per-axis speed limits of the robot [m/s].
    horizon : float
        ``T_f`` [s].
    """

    def __init__(self, mode: str, v_lim: Sequence[float], horizon: float) -> None:
        if mode not in ACTION_MODES:
            raise ValueError(f"action_mode: must be one of {ACTION_MODES}, got {mode!r}")
        self.mode = mode
        self.v_lim = np.asarray(v_lim, dtype=float).reshape(3)
        if np.any(self.v_lim < 0) or not np.all(np.isfinite(self.v_lim)):
            raise ValueError(f"v_lim: must be finite and >= 0, got {self.v_lim}")
        self.horizon = float(horizon)
        if self.horizon <= 0:
            raise ValueError(f"horizon: must be > 0, got {horizon}")
        self.dim = 3 if mode == "velocity" else 6
        self.space = spaces.Box(-1.0, 1.0, shape=(self.dim,), dtype=np.float32)

    @classmethod
    def from_env(cls, env: HeatMonitoringEnv, agent: str) -> ActionMap:
        """The map of ``agent`` in ``env`` (its limits, ``T_f`` and the env's action mode)."""
        team = env.unwrapped.world.team
        j = env.unwrapped.possible_agents.index(agent)
        v_lim = tuple(team.speed_box[j])
        return cls(env.unwrapped.action_mode, v_lim, env.unwrapped.world.horizon)

    def __call__(self, action: Any, position: Any, velocity: Any) -> NDArray[np.float32]:
        """The env action for normalised ``action`` from the agent's ``position``, ``velocity``."""
        a = np.clip(np.asarray(action, dtype=float).reshape(self.dim), -1.0, 1.0)
        if self.mode == "velocity":
            return (a * self.v_lim).astype(np.float32)
        p = np.asarray(position, dtype=float).reshape(3)
        v = np.asarray(velocity, dtype=float).reshape(3)
        reach = self.v_lim * self.horizon
        fixed = bezier.continuity_points(p, v, self.horizon)  # (18)-(19)
        cp = np.vstack([fixed, p + a[:3] * reach, p + a[3:] * reach])
        return cp.ravel().astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        """The map's parameters (saved in ``train_config.json``)."""
        return {"mode": self.mode, "v_lim": self.v_lim.tolist(), "horizon": self.horizon}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ActionMap:
        """The inverse of :meth:`to_dict`."""
        return cls(d["mode"], d["v_lim"], d["horizon"])
