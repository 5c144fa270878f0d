"""Training on a family of scenarios: one SB3 vector env over batched envs of several M
(and team sizes), every observation in one :class:`~agents.rl.tokens.TokenLayout`.

:class:`MixedSetVecEnv` concatenates the slots of several
:class:`agents.rl.batched.NormalizedActionVecEnv` (one per member of the family, e.g.
``campaign_scenario`` with ``pois.random.count`` = 3 .. 9); every copy draws new random
POIs at each reset, from its own seed. Slots ``[o_k, o_k + B_k N_k)`` belong to member
``k``; ``seed(s)`` seeds copy ``e`` of member ``k`` with ``s + c_k + e`` (``c_k``: the
copies of the members before it), so no two copies share a seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from .tokens import TokenLayout, env_shape, heat_view

__all__ = ["MixedSetVecEnv", "make_family_vec_env"]


class MixedSetVecEnv(VecEnv):
    """Several batched vector envs as one, observations in a common set layout.

    Parameters
    ----------
    venvs : sequence of NormalizedActionVecEnv
        The members (same action mode); each keeps its own M and N.
    layout : TokenLayout
        Must hold every member's M and N.
    time_feature : bool
        Keep ``t / T`` (False: set to 0, as the family's episodes differ in length).
    poi_order : {"set", "heat"}
        ``"heat"``: the POI tokens hottest first (the sorted MLP).
    top_k : int, optional
        With ``poi_order="heat"``: only the ``top_k`` hottest POI tokens
        (:func:`agents.rl.tokens.heat_view`; observations in ``TokenLayout(top_k, n_max)``).
    """

    def __init__(self, venvs: Sequence[VecEnv], layout: TokenLayout, time_feature: bool = False,
                 poi_order: str = "set", top_k: int | None = None) -> None:
        if poi_order not in ("set", "heat"):
            raise ValueError(f"poi_order: must be 'set' or 'heat', got {poi_order!r}")
        if top_k is not None and (poi_order != "heat" or not 1 <= int(top_k) <= layout.m_max):
            raise ValueError(f"top_k: needs poi_order 'heat' and must be in [1,"
                             f" {layout.m_max}], got {top_k!r}")
        self.top_k = None if top_k is None else int(top_k)
        self.venvs = list(venvs)
        if not self.venvs:
            raise ValueError("venvs: give at least one member")
        self.layout, self.time_feature, self.poi_order = layout, bool(time_feature), poi_order
        self._shape = []  # (m, n, mask) per member
        for v in self.venvs:
            m, n = v.batch.world.m, v.batch.n_agents
            self._shape.append((m, n, env_shape(v.observation_space.shape[0], m, n)))
        self._bounds = np.cumsum([0] + [v.num_envs for v in self.venvs])
        self._copies = np.cumsum([0] + [v.batch.n_copies for v in self.venvs])
        size = layout.size if top_k is None else TokenLayout(int(top_k), layout.n_max).size
        box = spaces.Box(-np.inf, np.inf, (size,), np.float32)
        super().__init__(int(self._bounds[-1]), box, self.venvs[0].action_space)
        self._actions: np.ndarray | None = None

    def _convert(self, k: int, obs: np.ndarray) -> np.ndarray:
        m, n, mask = self._shape[k]
        o = self.layout.convert(obs, m, n, mask, time_feature=self.time_feature)
        return heat_view(o, self.layout, self.top_k) if self.poi_order == "heat" else o

    def reset(self) -> np.ndarray:
        return np.concatenate([self._convert(k, v.reset()) for k, v in enumerate(self.venvs)])

    def seed(self, seed: int | None = None) -> list[int | None]:
        out: list[int | None] = []
        for k, v in enumerate(self.venvs):
            out += v.seed(None if seed is None else int(seed) + int(self._copies[k]))
        return out

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rew, done, infos = [], [], [], []
        assert self._actions is not None
        for k, v in enumerate(self.venvs):
            o, r, d, inf = v.step(self._actions[self._bounds[k]:self._bounds[k + 1]])
            for info in inf:
                if "terminal_observation" in info:
                    info["terminal_observation"] = self._convert(
                        k, info["terminal_observation"][None])[0]
            obs.append(self._convert(k, o))
            rew.append(r)
            done.append(d)
            infos += inf
        return np.concatenate(obs), np.concatenate(rew), np.concatenate(done), infos

    def close(self) -> None:
        for v in self.venvs:
            v.close()

    def _member(self, i: int) -> tuple[int, int]:
        k = int(np.searchsorted(self._bounds, i, side="right") - 1)
        return k, i - int(self._bounds[k])

    def _each(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [int(indices)] if isinstance(indices, (int, np.integer)) else list(indices)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [self.venvs[k].get_attr(attr_name, [j])[0]
                for k, j in map(self._member, self._each(indices))]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for k, j in map(self._member, self._each(indices)):
            self.venvs[k].set_attr(attr_name, value, [j])

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                   **method_kwargs: Any) -> list[Any]:
        return [self.venvs[k].env_method(method_name, *method_args, indices=[j],
                                         **method_kwargs)[0]
                for k, j in map(self._member, self._each(indices))]

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False for _ in self._each(indices)]


def make_family_vec_env(config: Any, counts: Sequence[int], copies: int, layout: TokenLayout,
                        *, action_mode: str = "velocity", action_hold: int = 1,
                        poi_order: str = "set", overrides: dict[str, Any] | None = None,
                        monitor: bool = True, extra: Sequence[Any] = (),
                        duration: float | None = None, top_k: int | None = None) -> VecEnv:
    """One member per POI count in ``counts`` (``pois.random.count``), ``copies`` copies
    each, then one per scenario of ``extra`` (its own POIs; only ``duration`` [s]
    overridden), as a :class:`MixedSetVecEnv` (in ``VecMonitor``; ``top_k``: its
    argument)."""
    from stable_baselines3.common.vec_env import VecMonitor

    import heatmon_env
    from heatmon_env.scenario import load_scenario

    from .batched import NormalizedActionVecEnv

    dur = {} if duration is None else {"duration": float(duration)}
    scenarios = [load_scenario(config, **{**(overrides or {}), **dur, "pois.random.count": int(m)})
                 for m in counts] + [load_scenario(x, **dur) for x in extra]
    members = []
    for sc in scenarios:
        members.append(NormalizedActionVecEnv(
            heatmon_env.vector_env(sc, int(copies), action_mode=action_mode),
            action_hold=action_hold))
    venv: VecEnv = MixedSetVecEnv(members, layout, time_feature=False, poi_order=poi_order,
                                  top_k=top_k)
    return VecMonitor(venv) if monitor else venv
