"""TorchRL's PettingZooWrapper takes the env as it is: specs, rollouts, and values that
agree with the plain env's for the same seed and actions."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

torchrl = pytest.importorskip("torchrl")
import torch
from short_scenarios import short
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import heatmon_env
from heatmon_env.scenario import list_configs

DOC = Path(__file__).resolve().parent.parent / "docs" / "learned.md"
STEPS = 50
# TorchRL warns that it is tested with PettingZoo 1.24.3; the project uses 1.27
pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested")


def _snippet() -> str:
    text = DOC.read_text().split("## Other RL libraries", 1)[1]
    return re.findall(r"```python\n(.*?)```", text, flags=re.DOTALL)[0]


def test_the_documented_snippet_runs():
    """The docs' TorchRL example, as written: shapes it states, and a reward that is the
    team's (the same for every agent) and negative (heat is a cost)."""
    ns: dict = {}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "PettingZoo in TorchRL is tested")
        exec(compile(_snippet(), str(DOC), "exec"), ns)
    td = ns["td"]
    assert td.shape == (STEPS,) and ns["env"].group_map == {"uav": ["uav_0", "uav_1", "uav_2"]}
    assert ns["reward"].shape == (STEPS, 3, 1) and ns["d_min"].shape == (STEPS, 3)
    assert ns["others"].shape == (STEPS, 3, 2, 4, 3)
    r = ns["reward"][..., 0]
    assert (r < 0).all() and (r == r[:, :1]).all()
    assert bool(td["next", "done"][-1]) and not td["next", "done"][:-1].any()  # T = 2.5 s


def _replay(name: str, td, group_map: dict[str, list[str]], seed: int) -> None:
    """Step the plain env with the actions TorchRL sent; compare everything it returned."""
    env = heatmon_env.parallel_env(short(name, 0.05 * STEPS))
    groups = {ag: (g, i) for g, ags in group_map.items() for i, ag in enumerate(ags)}
    obs, infos = env.reset(seed=seed)
    for k in range(STEPS):
        cur = td[k]
        actions = {ag: cur[g, "action"][i].numpy() for ag, (g, i) in groups.items()}
        for ag, (g, i) in groups.items():  # what the wrapper showed before the step
            np.testing.assert_array_equal(cur[g, "observation"][i].numpy(), obs[ag])
        obs, rew, term, trunc, infos = env.step(actions)
        nxt = cur["next"]
        for ag, (g, i) in groups.items():
            assert float(nxt[g, "reward"][i, 0]) == pytest.approx(rew[ag], rel=1e-6)
            assert bool(nxt[g, "truncated"][i, 0]) == trunc[ag] == (k == STEPS - 1)
            assert not bool(nxt[g, "terminated"][i, 0]) and not term[ag]
            np.testing.assert_array_equal(nxt[g, "observation"][i].numpy(), obs[ag])
            info = nxt[g, "info"]
            assert set(info.keys()) == set(infos[ag])
            for key, val in infos[ag].items():
                np.testing.assert_allclose(info[key][i].numpy(), np.float32(val), rtol=0,
                                           atol=0, err_msg=key)
        np.testing.assert_allclose(nxt["state"].numpy(), env.state(), rtol=0, atol=0)
    assert env.agents == []


@pytest.mark.parametrize("name", list_configs())
def test_wrapped_config_passes_spec_checks_and_replays(name):
    """``check_env_specs`` passes, and a 50-step random rollout from ``reset(seed)`` is the
    plain env's episode for the same seed and actions, down to every info entry."""
    env = PettingZooWrapper(env=heatmon_env.parallel_env(short(name, 0.05 * STEPS)),
                            return_state=True)
    check_env_specs(env)
    torch.manual_seed(0)
    td = env.rollout(STEPS, tensordict=env.reset(seed=7), auto_reset=False)
    assert td.shape == (STEPS,)
    # the random actions spread over the action box: the robots were really driven
    for g in env.group_map:
        act = td[g, "action"]
        assert float(act.std()) > 0.1
    _replay(name, td, env.group_map, seed=7)


def test_aec_form_with_a_mask():
    """The AEC form (``heatmon_env.env``) needs ``use_mask=True``: one group per agent, one
    agent acting per TorchRL step, so the time advances once every N steps."""
    env = PettingZooWrapper(env=heatmon_env.env("three_uav_kd1", duration=0.5), use_mask=True)
    assert env.group_map == {a: [a] for a in ("uav_0", "uav_1", "uav_2")}
    check_env_specs(env)
    td = env.rollout(9, tensordict=env.reset(seed=0), auto_reset=False)
    t = td["next", "uav_0", "info", "t"][:, 0].numpy()
    # the world steps when the last of the three has acted
    np.testing.assert_allclose(t, 0.05 * ((np.arange(9) + 1) // 3), rtol=0, atol=1e-7)
