"""Loading a learned policy runs no code from its folder unless the folder is trusted."""

from __future__ import annotations

import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.base import make_policy  # noqa: E402
from agents.learned import LearnedPolicy, UntrustedModelError  # noqa: E402

SHIPPED = Path(__file__).resolve().parent.parent / "models" / "ppo_campaign"


class _Payload:
    """Unpickling this writes a marker file: code from the folder ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "ran"))


def _copy(tmp_path: Path) -> Path:
    d = tmp_path / "model"
    shutil.copytree(SHIPPED, d)
    return d


def test_safe_load_acts_as_the_trusted_load():
    safe = LearnedPolicy(SHIPPED)
    trusted = LearnedPolicy(SHIPPED, trust=True)
    rng = np.random.default_rng(0)
    for _ in range(5):
        o = rng.uniform(-1, 1, safe.obs_shape).astype(np.float32)
        np.testing.assert_array_equal(safe.normalize(o), trusted.normalize(o))
        np.testing.assert_array_equal(safe.normalized_action(o), trusted.normalized_action(o))


def test_a_pickled_payload_is_not_run_by_default(tmp_path):
    d = _copy(tmp_path)
    (d / "obs_normalization.npz").unlink()
    marker = tmp_path / "marker"
    (d / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(UntrustedModelError, match="vecnormalize.pkl is a pickle"):
        make_policy(f"learned:{d}", ["uav_0"])
    assert not marker.exists()
    # trusted, the folder's code runs: that is what trust means (and why it is opt-in)
    with pytest.raises(AttributeError):
        LearnedPolicy(d, trust=True)  # the payload is not a VecNormalize
    assert marker.read_text() == "ran"


def test_an_unknown_pickled_entry_in_the_model_is_refused(tmp_path):
    d = _copy(tmp_path)
    model = d / "model.zip"
    with zipfile.ZipFile(model) as z:
        files = {n: z.read(n) for n in z.namelist()}
    data = json.loads(files["data"])
    data["surprise"] = {":type:": "<class 'object'>", ":serialized:": "gAROLg=="}
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(model, "w") as z:
        for n, b in files.items():
            z.writestr(n, b)
    with pytest.raises(UntrustedModelError, match=r"\['surprise'\]"):
        LearnedPolicy(d)


def test_a_model_trained_with_action_hold_decides_every_k_periods(tmp_path, monkeypatch):
    d = _copy(tmp_path)
    cfg = json.loads((d / "train_config.json").read_text())
    cfg["action_hold"] = 3
    (d / "train_config.json").write_text(json.dumps(cfg))
    team = make_policy(f"learned:{d}", ["uav_0"])
    pol = team.policies["uav_0"]
    decisions = []
    real = pol.normalized_action
    monkeypatch.setattr(pol, "normalized_action",
                        lambda o: decisions.append(1) or real(o))
    import heatmon_env

    env = heatmon_env.parallel_env(cfg["config"].split("/")[-1].removesuffix(".yaml"),
                                   action_mode=pol.action_mode, duration=0.5)
    obs, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    while env.agents:
        obs, *_, infos = env.step(team.act(obs, infos))
    assert len(decisions) == 4  # calls 0, 3, 6, 9 of the 10 periods
    team.reset(env, seed=0)
    assert pol._calls == 0 and pol._held is None
