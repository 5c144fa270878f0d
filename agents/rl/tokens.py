"""The set view of an observation: the POIs and the teammates as padded sets of tokens.

The env's observation of agent ``j`` (:class:`heatmon_env.parallel.HeatMonitoringEnv`) is
``[p_j (3), v_j (3), cos, sin, t / T]``, then one block per POI slot ``[mu_i - p_j (2),
xi_i]`` (with ``, mask_i`` when the scenario has POI events), then one block per teammate
``[p_r - p_j (3), c_r - p_j (12)]`` (its relative position and its curve's four control
points). Its length depends on M and N, and the order of the blocks carries no meaning.

:class:`TokenLayout` is one fixed length for every scenario with at most ``m_max`` POIs
and ``n_max`` agents: the 9 own entries, then ``m_max`` POI tokens ``[dx, dy, xi,
present]`` and ``n_max - 1`` teammate tokens ``[15 entries, present]``; a token that is no
POI (padding, or a POI the event mask switches off) or no teammate has ``present = 0`` and
zeros elsewhere. :class:`agents.rl.set_policy.SetExtractor` reads it as two sets, so the
network is the same for every M and N; the sorted MLP reads the same layout with the POI
tokens hottest first (:func:`sort_tokens_by_heat`), all ``m_max`` of them or only the
``top_k`` hottest (:func:`heat_view`: a fixed input for every M, the coldest POIs left out
when M > ``top_k``, padding tokens when M < ``top_k``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .observation import POI_START, TIME_FEATURE_INDEX

__all__ = ["MATE_WIDTH", "POI_WIDTH", "SELF_WIDTH", "TokenLayout", "env_shape", "heat_view",
           "sort_tokens_by_heat"]

SELF_WIDTH = POI_START  # [p, v, cos, sin, t / T]
POI_WIDTH = 4  # [dx, dy, xi, present]
MATE_WIDTH = 16  # [dp (3), control points - p (12), present]
_MATE_ENV = 15


def env_shape(obs_dim: int, n_pois: int, n_agents: int) -> bool:
    """Whether an env observation of ``obs_dim`` entries carries the events' POI mask."""
    plain = SELF_WIDTH + 3 * n_pois + 15 * (n_agents - 1)
    if obs_dim == plain:
        return False
    if obs_dim == SELF_WIDTH + POI_WIDTH * n_pois + 15 * (n_agents - 1):
        return True
    raise ValueError(f"observation: {obs_dim} entries fit neither layout of {n_pois} POIs"
                     f" and {n_agents} agents")


@dataclass(frozen=True)
class TokenLayout:
    """The padded set layout for at most ``m_max`` POIs and ``n_max`` agents."""

    m_max: int
    n_max: int = 1

    def __post_init__(self) -> None:
        for name, lo in (("m_max", 1), ("n_max", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name}: must be an integer >= {lo}, got {v!r}")

    @property
    def size(self) -> int:
        """Entries of one observation in this layout."""
        return SELF_WIDTH + POI_WIDTH * self.m_max + MATE_WIDTH * (self.n_max - 1)

    def to_dict(self) -> dict[str, int]:
        return {"m_max": int(self.m_max), "n_max": int(self.n_max)}

    def split(self, obs: Any) -> tuple[Any, Any, Any]:
        """``(self (..., 9), pois (..., m_max, 4), mates (..., n_max - 1, 16))`` of
        observations in this layout (numpy arrays or torch tensors)."""
        lead = tuple(obs.shape[:-1])
        a, b = SELF_WIDTH, SELF_WIDTH + POI_WIDTH * self.m_max
        pois = obs[..., a:b].reshape(lead + (self.m_max, POI_WIDTH))
        mates = obs[..., b:].reshape(lead + (self.n_max - 1, MATE_WIDTH))
        return obs[..., :a], pois, mates

    def convert(self, obs: Any, n_pois: int, n_agents: int, poi_mask: bool = False, *,
                time_feature: bool = True) -> NDArray[np.float32]:
        """Env observations ``(..., D)`` of a scenario with ``n_pois`` POI slots and
        ``n_agents`` agents (``poi_mask``: the blocks carry the events' mask bit) in this
        layout; ``time_feature=False`` sets ``t / T`` to 0 as in
        :func:`agents.rl.observation.drop_time_feature`."""
        o = np.asarray(obs, dtype=np.float32)
        m, n = int(n_pois), int(n_agents)
        if m > self.m_max or n > self.n_max:
            raise ValueError(f"observation: {m} POIs and {n} agents do not fit a set layout of"
                             f" at most {self.m_max} POIs and {self.n_max} agents")
        w = 4 if poi_mask else 3
        need = SELF_WIDTH + w * m + _MATE_ENV * (n - 1)
        if o.shape[-1] != need:
            raise ValueError(f"observation: {o.shape[-1]} entries, expected {need} for {m}"
                             f" POIs, {n} agents{' with the POI mask' if poi_mask else ''}")
        lead = o.shape[:-1]
        out = np.zeros(lead + (self.size,), np.float32)
        out[..., :SELF_WIDTH] = o[..., :SELF_WIDTH]
        if not time_feature:
            out[..., TIME_FEATURE_INDEX] = 0.0
        src = o[..., SELF_WIDTH:SELF_WIDTH + w * m].reshape(lead + (m, w))
        present = src[..., 3] > 0.5 if poi_mask else np.ones(lead + (m,), bool)
        pois = np.zeros(lead + (self.m_max, POI_WIDTH), np.float32)
        pois[..., :m, :3] = np.where(present[..., None], src[..., :3], 0.0)
        pois[..., :m, 3] = present
        b = SELF_WIDTH + POI_WIDTH * self.m_max
        out[..., SELF_WIDTH:b] = pois.reshape(lead + (-1,))
        if self.n_max > 1:
            mates = np.zeros(lead + (self.n_max - 1, MATE_WIDTH), np.float32)
            if n > 1:
                mates[..., :n - 1, :_MATE_ENV] = o[..., SELF_WIDTH + w * m:].reshape(
                    lead + (n - 1, _MATE_ENV))
                mates[..., :n - 1, _MATE_ENV] = 1.0
            out[..., b:] = mates.reshape(lead + (-1,))
        return out


def sort_tokens_by_heat(obs: Any, layout: TokenLayout) -> NDArray[np.float32]:
    """A copy of observations in ``layout`` with the POI tokens in decreasing order of heat,
    the present ones first (a stable sort: equal heats keep their order)."""
    o = np.array(obs, dtype=np.float32, copy=True)
    _, pois, _ = layout.split(o)
    key = np.where(pois[..., 3] > 0.5, -pois[..., 2], np.inf)
    order = np.argsort(key, axis=-1, kind="stable")
    pois = np.take_along_axis(pois, order[..., None], axis=-2)
    o[..., SELF_WIDTH:SELF_WIDTH + POI_WIDTH * layout.m_max] = pois.reshape(
        o.shape[:-1] + (-1,))
    return o


def heat_view(obs: Any, layout: TokenLayout, top_k: int | None = None) -> NDArray[np.float32]:
    """The sorted-MLP view of observations in ``layout``: the POI tokens hottest first
    (:func:`sort_tokens_by_heat`), then, with ``top_k``, only the ``top_k`` first kept (the
    result is in ``TokenLayout(top_k, layout.n_max)``; sorting before truncating makes it
    permutation-invariant in the POIs)."""
    o = sort_tokens_by_heat(obs, layout)
    if top_k is None:
        return o
    k = int(top_k)
    if not 1 <= k <= layout.m_max:
        raise ValueError(f"top_k: must be an integer in [1, {layout.m_max}] (the layout's"
                         f" m_max), got {top_k!r}")
    a, b = SELF_WIDTH + POI_WIDTH * k, SELF_WIDTH + POI_WIDTH * layout.m_max
    return np.concatenate([o[..., :a], o[..., b:]], axis=-1)
