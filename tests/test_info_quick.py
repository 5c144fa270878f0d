"""The entries a controller reads each period, made alone (``heatmon_env.info_lazy``).

Reading one of :data:`~heatmon_env.info_lazy.QUICK_KEYS` of an unfilled array-view info
makes those entries and no other (the view stays unbuilt); each equals the whole build's
(values, dtype, shape), the fill keeps the very objects read and the whole build's key
order, and the structured view is made whole as before.
"""

from __future__ import annotations

import numpy as np
import pytest

from heatmon_env.heatmon_v0 import parallel_env
from heatmon_env.info_lazy import QUICK_KEYS


@pytest.mark.parametrize("config", ["three_uav_kd1", "single_uav"])
def test_quick_entries_equal_the_whole_build(config):
    lazy, eager = parallel_env(config), parallel_env(config)
    rng = np.random.default_rng(1)
    infos, ref = lazy.reset(seed=2)[1], eager.reset(seed=2)[1]
    for _ in range(4):
        acts = {a: rng.uniform(0.5, 2.0, 12) for a in lazy.agents}
        infos, ref = lazy.step(acts)[4], eager.step(acts)[4]
        got = {a: {k: info[k] for k in sorted(QUICK_KEYS)} for a, info in infos.items()}
        assert lazy._infos._arrays is None and not any(i.is_built for i in infos.values())
        for a, info in infos.items():
            want = dict(ref[a])  # built whole at once
            for k, v in got[a].items():
                assert k in info and info.get(k) is v
                assert v.dtype == want[k].dtype and v.shape == want[k].shape, k
                np.testing.assert_array_equal(v, want[k], err_msg=k)
            assert list(info) == list(want)  # the fill: the whole build's order...
            assert all(info[k] is v for k, v in got[a].items())  # ...keeping what was read
            assert info["safety_total_steps"] == want["safety_total_steps"]

def test_quick_entries_are_the_views_own_once_it_is_built():
    env = parallel_env("three_uav_kd1")
    env.reset(seed=0)
    infos = env.step({a: np.ones(12) for a in env.agents})[4]
    dict(infos["uav_0"])  # builds every agent's array view
    assert infos["uav_1"]["xi"] is env._infos.arrays()["uav_1"]["xi"]


def test_structured_infos_are_built_whole():
    env = parallel_env("three_uav_kd1", info_mode="structured")
    env.reset(seed=0)
    info = env.step({a: np.ones(12) for a in env.agents})[4]["uav_0"]
    assert info["position"].shape == (3,) and info.is_built
    assert "others_control_points" not in info and "others" in info
