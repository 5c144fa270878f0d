"""Views of the env's observation for learning (the env's layout is never changed).

The observation of agent ``j`` starts with ``[p_j (3), v_j (3), cos theta_j, sin theta_j,
t / T]`` (:class:`heatmon_env.parallel.HeatMonitoringEnv`). ``t / T`` is scaled by the
episode length, which differs between a training run on short episodes and a deployment
on the scenario's: a policy that reads it sees at deployment values it was not trained
on. :func:`drop_time_feature` sets that entry to 0 (a constant, which the observation
normalisation maps to 0 as well); training with ``time_feature=False`` records it in
``train_config.json`` and :class:`agents.learned.LearnedPolicy` applies the same.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["TIME_FEATURE_INDEX", "drop_time_feature"]

#: index of ``t / T`` in every agent's observation
TIME_FEATURE_INDEX = 8


def drop_time_feature(observation: Any) -> NDArray[np.float32]:
    """A copy of one observation (..., obs_dim) or a batch with ``t / T`` set to 0."""
    o = np.array(observation, dtype=np.float32, copy=True)
    o[..., TIME_FEATURE_INDEX] = 0.0
    return o
