"""Views of the env's observation for learning (the env's layout is never changed).

The observation of agent ``j`` starts with ``[p_j (3), v_j (3), cos theta_j, sin theta_j,
t / T]`` (:class:`heatmon_env.parallel.HeatMonitoringEnv`), then one block
``[mu_i - p_j (2), xi_i]`` per POI. Two views change what the learner sees:

- ``t / T`` is scaled by the episode length, which differs between a training run on
  short episodes and a deployment on the scenario's: a policy that reads it sees at
  deployment values it was not trained on. :func:`drop_time_feature` sets that entry to 0
  (a constant, which the observation normalisation maps to 0 as well).
- The POIs are a set, not a sequence: with random POIs, which POI sits in which block says
  nothing, and an MLP must learn the same rule once per block. :func:`sort_pois_by_heat`
  puts the blocks in decreasing order of heat (ties in the env's order), so the first
  block is always the hottest POI.

Training records both choices in ``train_config.json`` (``time_feature``, ``poi_order``)
and :class:`agents.learned.LearnedPolicy` applies the same view.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["POI_ORDERS", "POI_START", "TIME_FEATURE_INDEX", "drop_time_feature",
           "learner_view", "sort_pois_by_heat"]

#: index of ``t / T`` in every agent's observation
TIME_FEATURE_INDEX = 8
#: index of the first POI block ``[mu_x - p_x, mu_y - p_y, xi]``
POI_START = 9
#: ``"env"``: the env's POI order; ``"heat"``: hottest first
POI_ORDERS = ("env", "heat")


def drop_time_feature(observation: Any) -> NDArray[np.float32]:
    """A copy of one observation (..., obs_dim) or a batch with ``t / T`` set to 0."""
    o = np.array(observation, dtype=np.float32, copy=True)
    o[..., TIME_FEATURE_INDEX] = 0.0
    return o


def sort_pois_by_heat(observation: Any, n_pois: int) -> NDArray[np.float32]:
    """A copy of one observation (..., obs_dim) or a batch with its ``n_pois`` POI blocks
    in decreasing order of heat ``xi`` (a stable sort: equal heats keep the env's order);
    the entries before and after the blocks are unchanged."""
    o = np.array(observation, dtype=np.float32, copy=True)
    m = int(n_pois)
    end = POI_START + 3 * m
    if m < 0 or end > o.shape[-1]:
        raise ValueError(f"n_pois: must be in [0, {(o.shape[-1] - POI_START) // 3}] for an"
                         f" observation of {o.shape[-1]} entries, got {n_pois}")
    blocks = o[..., POI_START:end].reshape(o.shape[:-1] + (m, 3))
    order = np.argsort(-blocks[..., 2], axis=-1, kind="stable")
    blocks = np.take_along_axis(blocks, order[..., None], axis=-2)
    o[..., POI_START:end] = blocks.reshape(o.shape[:-1] + (3 * m,))
    return o


def learner_view(observation: Any, *, time_feature: bool = True, poi_order: str = "env",
                 n_pois: int = 0) -> NDArray[np.float32]:
    """The observation as the learner sees it (float32; a copy when anything changes)."""
    if poi_order not in POI_ORDERS:
        raise ValueError(f"poi_order: must be one of {POI_ORDERS}, got {poi_order!r}")
    o = np.asarray(observation, dtype=np.float32)
    if not time_feature:
        o = drop_time_feature(o)
    if poi_order == "heat":
        o = sort_pois_by_heat(o, n_pois)
    return o
