"""One model for a family of scenarios: PPO on random scenarios of several M at once.

:func:`train_family` trains a shared-parameter PPO policy on a
:class:`agents.rl.mixed.MixedSetVecEnv` (one batched env per POI count, every
observation in one :class:`~agents.rl.tokens.TokenLayout`), with either the
permutation-invariant :class:`~agents.rl.set_policy.SetExtractor` (``policy="set"``) or
an MLP over the same layout with the POI tokens hottest first (``policy="mlp"``; its
entries standardised by ``VecNormalize``; ``top_k``: only the ``top_k`` hottest tokens,
:func:`agents.rl.tokens.heat_view`). Every ``eval_every`` decisions
it measures the held-out heat cost on full-length episodes at each evaluation M (seeds
``seed + 30_000 + 100 M ..``, never used in training) and keeps the model of the lowest
geometric mean over the M (``best/``). The budget is CPU time of this process
(``time.process_time``), so that a shared machine gives the same run; an optional wall
time limit stops it earlier (then ``--timesteps`` set to ``timesteps_updated`` in
``train_config.json`` repeats it).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from heatmon_env.atomic import write_text
from heatmon_env.scenario import load_scenario

from .heat_eval import heat_cost
from .obs_normalization import OBS_NORMALIZATION, ObsNormalization
from .run_support import process_state, save_curve, save_model
from .set_policy import set_policy_kwargs
from .tokens import TokenLayout, heat_view

__all__ = ["family_curve", "family_heat_cost", "train_family", "train_from_family_config"]

#: seeds of the model-selection episodes: ``seed + SELECTION_SEED ..``
SELECTION_SEED = 30_000


def family_heat_cost(predict: Any, config: Any, m: int | None, layout: TokenLayout, n: int,
                     seed: int, *, action_hold: int, policy: str,
                     norm: ObsNormalization | None = None, duration: float | None = None,
                     overrides: dict[str, Any] | None = None,
                     top_k: int | None = None) -> np.ndarray:
    """Heat cost of ``n`` episodes (copies seeded ``seed + e``) at POI count ``m``
    (``None``: the scenario's own POIs)."""
    ov = dict(overrides or {})
    if m is not None:
        ov["pois.random.count"] = int(m)
    sc = load_scenario(config, **ov)
    m, n_agents = sc.poi_slots, len(sc.agent_names)

    def act(obs: np.ndarray) -> np.ndarray:
        o = layout.convert(obs, m, n_agents, False, time_feature=False)
        if policy == "mlp":
            o = heat_view(o, layout, top_k)
        if norm is not None:
            o = norm(o)
        return predict(o)

    return heat_cost(act, sc, int(n), int(seed), action_mode="velocity",
                     action_hold=action_hold, duration=duration)


def family_curve(log: dict[str, Any], path: str | Path,
                 references: dict[str, dict[str, float]] | None = None) -> Path | None:
    """Plot the held-out mean cost per evaluation M against the decisions of training
    (``references``: ``{name: {M: cost}}`` drawn as dashed lines); None without data."""
    import matplotlib.pyplot as plt

    if not log["steps"]:
        return None
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    steps = np.asarray(log["steps"]) / 1e6
    for m, costs in log["costs"].items():
        tag = f"M = {m}" if m.isdigit() else m
        line, = ax.plot(steps, costs, marker="o", label=f"{tag} (held-out mean)")
        for j, (name, ref) in enumerate((references or {}).items()):
            if m in ref:
                ax.axhline(ref[m], color=line.get_color(), ls=(":", "--", "-.")[j % 3],
                           lw=1, label=f"{name}, {tag}")
    ax.set_yscale("log")
    ax.set_xlabel("decisions (million, all slots)")
    ax.set_ylabel(f"∫ξᵀHξ dt per {log.get('duration') or 150:g} s episode")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    return save_curve(fig, path)


def train_family(config: Any, out: str | Path, *, counts: list[int], eval_counts: list[int],
                 policy: str = "set", timesteps: int = 10_000_000, cpu_limit_s: float = 1800.0,
                 seed: int = 0, copies: int = 8, action_hold: int = 5, duration: float = 50.0,
                 gamma: float = 0.98, n_steps: int = 64, batch_size: int = 512,
                 learning_rate: float = 3e-4, n_epochs: int = 5, net_arch: list[int] | None = None,
                 width: int = 64, eval_every: int = 250_000, eval_episodes: int = 6,
                 overrides: dict[str, Any] | None = None, torch_threads: int = 1,
                 wall_limit_s: float | None = None, stop: Any = None,
                 meta_extra: dict[str, Any] | None = None, extra: list[Any] | None = None,
                 eval_duration: float | None = None,
                 top_k: int | None = None) -> dict[str, Any]:
    """Train, save ``model.zip`` (the best by held-out cost) and ``train_config.json``.

    ``extra``: scenarios with their own POIs trained on beside the counts (``copies``
    each) and part of the model selection; ``eval_duration``: the length [s] of the
    selection episodes (default: each scenario's); ``top_k`` (``policy="mlp"`` only): the
    MLP reads the ``top_k`` hottest POI tokens. Returns the metadata written
    (``train_config.json`` holds it plus ``meta_extra``).
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from .mixed import make_family_vec_env

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ov = dict(overrides or {})
    probe = load_scenario(config, **ov)
    extras = [load_scenario(x) for x in (extra or [])]
    n_agents = max([len(probe.agent_names)] + [len(x.agent_names) for x in extras])
    layout = TokenLayout(max([*counts, *eval_counts] + [x.poi_slots for x in extras]), n_agents)
    order = "set" if policy == "set" else "heat"
    if top_k is not None and policy != "mlp":
        raise ValueError(f"top_k: needs policy 'mlp' (the sorted view), got policy {policy!r}")
    venv = make_family_vec_env(config, counts, copies, layout, action_hold=action_hold,
                               poi_order=order, overrides=ov, extra=extras,
                               duration=float(duration), top_k=top_k)
    # model selection: every evaluation M of the main scenario, then each extra scenario
    selection: list[tuple[str, Any, int | None, dict[str, Any]]] = (
        [(str(m), config, int(m), ov) for m in eval_counts]
        + [(x.name, x, None, {}) for x in extras])
    venv = VecNormalize(venv, norm_obs=policy == "mlp", norm_reward=True, clip_obs=10.0,
                        gamma=gamma)
    venv.seed(int(seed))
    arch = list(net_arch or [128, 128])
    pk = set_policy_kwargs(layout, arch, width) if policy == "set" else {"net_arch": arch}
    log: dict[str, Any] = {"steps": [], "cpu_s": [], "costs": {k: [] for k, *_ in selection},
                           "geo_mean": [], "best_steps": None, "best_geo_mean": None,
                           "duration": eval_duration}
    best_dir = out / "best"
    best_dir.mkdir(exist_ok=True)
    cpu0, wall0 = time.process_time(), time.monotonic()

    class Budget(BaseCallback):
        def _evaluate(self) -> None:
            vn = self.model.get_vec_normalize_env()
            norm = ObsNormalization.from_vecnormalize(vn) if vn.norm_obs else None

            def predict(o: np.ndarray) -> np.ndarray:
                return self.model.predict(o, deterministic=True)[0]

            means = []
            for key, sc, m, sov in selection:
                c = family_heat_cost(predict, sc, m, layout, eval_episodes,
                                     seed + SELECTION_SEED + 100 * (m or 0),
                                     action_hold=action_hold, policy=policy, norm=norm,
                                     overrides=sov, duration=eval_duration, top_k=top_k)
                log["costs"][key].append(float(c.mean()))
                means.append(float(c.mean()))
            geo = float(np.exp(np.mean(np.log(means))))
            log["steps"].append(int(self.num_timesteps))
            log["cpu_s"].append(time.process_time() - cpu0)
            log["geo_mean"].append(geo)
            if log["best_geo_mean"] is None or geo < log["best_geo_mean"]:
                log["best_geo_mean"], log["best_steps"] = geo, int(self.num_timesteps)
                save_model(self.model, best_dir / "model.zip")
                if norm is not None:
                    norm.save(best_dir / OBS_NORMALIZATION)
            write_text(out / "heat_eval.json", json.dumps(log, indent=1))

        def _on_step(self) -> bool:
            if self.num_timesteps // eval_every > self._done:
                self._done = self.num_timesteps // eval_every
                self._evaluate()
            if wall_limit_s is not None and time.monotonic() - wall0 >= wall_limit_s:
                return False
            if stop is not None and stop():  # Ctrl-C / SIGTERM: end here, save as at the end
                self.stopped = True
                return False
            return time.process_time() - cpu0 < cpu_limit_s

        def _on_training_start(self) -> None:
            self._done, self.stopped = 0, False

        def _on_training_end(self) -> None:
            self._evaluate()

    with process_state(torch_threads):
        model = PPO("MlpPolicy", venv, n_steps=int(n_steps), batch_size=int(batch_size),
                    learning_rate=learning_rate, gamma=gamma, gae_lambda=0.95, n_epochs=int(n_epochs),
                    clip_range=0.2, seed=int(seed), verbose=0, device="cpu",
                    policy_kwargs=pk)
        budget = Budget()
        model.learn(total_timesteps=int(timesteps), callback=budget, progress_bar=False)
    cpu = time.process_time() - cpu0
    rollout = int(n_steps) * venv.num_envs
    maps = {ag: m.to_dict() for ag, m in venv.venv.venv.venvs[0].action_maps.items()}
    venv.close()
    for name in ("model.zip", OBS_NORMALIZATION):  # the kept model is the best one
        src = best_dir / name
        if src.is_file():
            (out / name).write_bytes(src.read_bytes())
    meta = {
        "algo": "ppo", "action_mode": "velocity", "policy": policy,
        "set_layout": layout.to_dict(), "set_width": int(width) if policy == "set" else None,
        "observation_shape": [int(venv.observation_space.shape[0])], "net_arch": arch,
        "top_k": None if top_k is None else int(top_k), "action_maps": maps,
        "agents": list(maps),
        "norm_obs": policy == "mlp", "action_hold": int(action_hold), "time_feature": False,
        "poi_order": "set" if policy == "set" else "heat", "family_counts": list(counts),
        "family_extra": [x.name for x in extras],
        "seed": int(seed), "copies_per_member": int(copies), "duration": float(duration),
        "gamma": gamma, "n_steps": int(n_steps), "batch_size": int(batch_size),
        "learning_rate": learning_rate, "n_epochs": int(n_epochs),
        "timesteps": int(model.num_timesteps),
        # the decisions of the rollouts the model was updated on: --timesteps set to this
        # repeats a run a limit stopped mid-rollout
        "timesteps_updated": int(model.num_timesteps) // rollout * rollout
        if model.num_timesteps < int(timesteps) else int(model.num_timesteps),
        "cpu_time_s": cpu, "cpu_limit_s": float(cpu_limit_s),
        "wall_time_s": time.monotonic() - wall0, "wall_limit_s": wall_limit_s,
        "interrupted": bool(budget.stopped),
        "env_steps_per_cpu_s": model.num_timesteps * action_hold / max(cpu, 1e-9),
        "heat_eval": log, **(meta_extra or {}),
    }
    write_text(out / "train_config.json", json.dumps(meta, indent=2))
    family_curve(log, out / "learning_curve.png")
    return meta


def train_from_family_config(cfg: Any, stop: Any = None) -> Path:
    """:func:`train_family` from a :class:`agents.rl.config.TrainConfig` (``policy="set"``
    or a ``family``; ``stop()`` True ends learning there, as in :func:`agents.rl.train.train`,
    and the file says ``"interrupted": true``); its dump, with the scenario written out, goes to
    ``train_config.json["train"]``."""
    from .config import FamilyConfig

    fam = cfg.family or FamilyConfig()
    scenario = load_scenario(cfg.config, **cfg.overrides)
    extras = [load_scenario(x).model_dump(mode="json") for x in fam.extra]  # written out
    fam_record = fam.model_copy(update={"extra": extras})
    record = cfg.model_copy(update={"config": scenario.model_dump(mode="json"),
                                    "overrides": {}, "family": fam_record}).model_dump(mode="json")
    train_family(scenario, cfg.out, counts=fam.counts, eval_counts=fam.eval_counts,
                 policy=cfg.policy, timesteps=cfg.timesteps, cpu_limit_s=fam.cpu_limit,
                 seed=cfg.seed, copies=fam.copies, action_hold=cfg.action_hold,
                 duration=cfg.duration or scenario.duration, gamma=cfg.gamma,
                 n_steps=cfg.n_steps or 32, batch_size=cfg.batch_size or 1024,
                 learning_rate=cfg.learning_rate, n_epochs=fam.n_epochs,
                 net_arch=cfg.net_arch, width=fam.width, eval_every=fam.eval_every,
                 eval_episodes=fam.eval_episodes, torch_threads=cfg.torch_threads,
                 wall_limit_s=cfg.time_limit, stop=stop,
                 meta_extra={"train": record}, extra=extras or None,
                 eval_duration=fam.eval_duration, top_k=fam.top_k)
    return Path(cfg.out)
