"""Training a shared-parameter SB3 policy for all agents of a scenario (``heatmon train``).

The pipeline is, by default, :func:`agents.rl.batched.make_batched_vec_env` (the batched
env of :mod:`heatmon_env.vector`: B copies in numpy arrays -> normalised actions, optionally
held for several control periods -> SB3), or with ``vector=False``
:func:`agents.rl.wrappers.make_vec_env` (PettingZoo -> normalised actions -> SuperSuit ->
SB3), wrapped in ``VecNormalize``. Outputs in ``--out DIR``: ``model.zip``,
``vecnormalize.pkl`` (the observation statistics the policy needs) and
``train_config.json`` (everything needed to rebuild the env and the action map, plus the
measured throughput). TensorBoard logs (``tb/``), checkpoints (``checkpoints/``) and the
evaluation callback's best model and log (``eval/``) go to ``--log-dir`` (default DIR);
``learning_curve.png`` in DIR plots the evaluations' heat cost against the env steps, with
the costs of reference controllers (NMPC, PTF, hover) on the same seeds as horizontal lines
(:mod:`agents.rl.evaluation`).

Rewards: the env's reward reaches SB3 unchanged (``VecMonitor`` logs episode returns of
it). With ``--norm-reward`` (default) ``VecNormalize`` divides the reward seen by the
learner by the running standard deviation of the discounted return (no shift, so the
sign and the ordering of returns are kept; the statistics are saved in
``vecnormalize.pkl``); ``--no-norm-reward`` trains on the raw reward.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from heatmon_env.atomic import write_text
from heatmon_env.scenario import Scenario, load_scenario

from .config import TrainConfig, make_config
from .evaluation import (
    DEFAULT_REFERENCES,
    EVALUATIONS,
    evaluate_heat_cost,
    heat_cost_eval_callback,
    learning_curve,
    reference_costs,
    write_references,
)
from .run_support import (
    process_state,
    progress_callback,
    save_outputs,
    stop_callback,
    time_limit_callback,
)

__all__ = ["ALGOS", "learning_curve", "train", "train_from_config"]

ALGOS = ("ppo", "sac")


def train(
    config: str | Path | dict | Scenario,
    algo: str = "ppo",
    timesteps: int = 100_000,
    seed: int = 0,
    out: str | Path = "models/policy",
    *,
    n_envs: int | None = None,
    duration: float | None = None,
    action_mode: str = "velocity",
    log_dir: str | Path | None = None,
    norm_reward: bool = True,
    subprocess: bool | None = None,
    n_steps: int | None = None,
    batch_size: int | None = None,
    learning_rate: float = 3e-4,
    gamma: float = 0.99,
    eval_freq: int = 50_000,
    n_eval_episodes: int = 2,
    checkpoint_freq: int = 100_000,
    progress_bar: bool = True,
    torch_threads: int = 1,
    time_limit: float | None = None,
    overrides: dict[str, Any] | None = None,
    vector: bool = True,
    action_hold: int = 1,
    net_arch: list[int] | None = None,
    norm_obs: bool = True,
    references: Sequence[str] | None = DEFAULT_REFERENCES,
    reference_kwargs: dict[str, dict[str, Any]] | None = None,
    time_feature: bool = True,
    poi_order: str = "env",
    heat_eval_episodes: int = 0,
    heat_eval_freq: int | None = None,
    heat_eval_seed: int | None = None,
    keep: str = "last",
    ent_coef: float = 0.0,
    policy: str = "mlp",
    family: dict[str, Any] | None = None,
    stop: Callable[[], bool] | None = None,
) -> Path:
    """Train a shared-parameter policy and save it to ``out``.

    Parameters
    ----------
    config : str, Path, dict or Scenario
        The scenario.
    algo : {"ppo", "sac"}
    timesteps : int
        Total env steps over all slots (one slot per agent and env copy).
    seed : int
        Seeds SB3 (torch, numpy) and the envs (copy ``e`` resets with ``seed + e``; the
        evaluation env with ``seed + 10_000``).
    out : str or Path
        Directory receiving ``model.zip``, ``vecnormalize.pkl``, ``train_config.json``.
    n_envs : int, optional
        Env copies: of the batched env (``vector``, default 64), or SuperSuit's (default 2,
        in worker processes when ``subprocess``, the default when ``n_envs > 1``).
    duration : float, optional
        Episode length [s] used for training (default: the scenario's).
    action_mode : {"velocity", "bezier"}
        See :class:`agents.rl.action_map.ActionMap`.
    log_dir : str or Path, optional
        TensorBoard logs, checkpoints and evaluation outputs (default ``out``).
    norm_reward : bool
        Let ``VecNormalize`` scale the reward seen by the learner (see the module doc).
    n_steps, batch_size : int, optional
        PPO rollout length per slot (default ``2048 // slots``, at least 64) and minibatch
        size (default 256 for PPO, 256 for SAC).
    eval_freq, checkpoint_freq : int
        In env steps over all slots.
    n_eval_episodes : int
        Episodes of each evaluation: copies of the evaluation env, seeded
        ``seed + 10_000 + e`` at every evaluation (the same episodes each time).
    torch_threads : int
        ``torch.set_num_threads`` while learning (1 on a shared machine); the process's
        setting is restored afterwards.
    time_limit : float, optional
        Stop after this wall time [s] even if ``timesteps`` is not reached (the steps done
        are recorded in ``train_config.json``; repeating with ``--timesteps`` set to them
        reproduces the run).
    overrides : dict, optional
        Further scenario overrides.
    vector : bool
        Train on the batched env (default) rather than SuperSuit's copies.
    action_hold : int
        Control periods per decision (batched env only): each action is applied for this
        many periods (re-read from the state each period), rewards summed.
    net_arch : list of int, optional
        Hidden layer sizes of the policy and value networks (SB3's default: [64, 64]).
    norm_obs : bool
        Standardise observations with running statistics (``VecNormalize``).
    references : sequence of str or None
        Policy specs whose heat cost on the evaluation episodes (same seeds, same episode
        length) is measured once before training and drawn in ``learning_curve.png``
        (default ``nmpc, ptf, hover``; None or empty: none, faster).
    reference_kwargs : dict, optional
        Constructor arguments per reference spec (e.g. ``{"ptf": {"beta": 4.0}}``).
    time_feature : bool
        Keep the observation's ``t / T`` entry (batched env only); False sets it to 0 for
        the learner and, through ``train_config.json``, for ``LearnedPolicy``.
    poi_order : {"env", "heat"}
        The POI blocks in the env's order, or hottest first (batched env only;
        :mod:`agents.rl.observation`), recorded for ``LearnedPolicy`` like ``time_feature``.
    heat_eval_episodes : int
        Held-out evaluation on episodes of the scenario's own duration (batched env only,
        :mod:`.heat_eval`): this many copies seeded ``heat_eval_seed`` (default
        ``seed + 20_000``), every ``heat_eval_freq`` env steps (default ``eval_freq``),
        in place of the evaluation on training-length episodes; 0 turns it off.
    keep : {"last", "best"}
        The model written to ``out``: the last one, or the one of the lowest held-out
        heat cost (needs ``heat_eval_episodes > 0``).
    ent_coef : float
        PPO's entropy bonus.
    policy : {"mlp", "set"}
        An MLP over the env's observation, or the permutation-invariant set network
        (:mod:`agents.rl.set_policy`; trained by :mod:`agents.rl.family`).
    family : dict, optional
        :class:`agents.rl.config.FamilyConfig`: one model for several POI counts
        (:func:`agents.rl.family.train_family`; the scenario's ``pois.random.count`` is
        replaced by each member's).
    stop : callable, optional
        Asked at every env step; once it returns True learning ends there (the CLI passes
        its Ctrl-C / SIGTERM flag). The model so far is saved as at the end, and
        ``train_config.json`` says ``"interrupted": true``.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    KeyboardInterrupt
        When one ended ``learn``: raised again after the model so far and
        ``train_config.json`` (``"interrupted": true``) are saved.
    """
    settings = {k: v for k, v in locals().items() if k != "stop"}
    return train_from_config(make_config(**settings), stop=stop)


def train_from_config(cfg: TrainConfig, stop: Callable[[], bool] | None = None) -> Path:
    """Train from one :class:`~agents.rl.config.TrainConfig` (:func:`train` builds it from
    its arguments); ``train_config.json`` records it under ``"train"``."""
    if cfg.policy == "set" or cfg.family is not None:
        from .family import train_from_family_config

        return train_from_family_config(cfg, stop)
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.vec_env import VecNormalize, sync_envs_normalization

    from .wrappers import make_vec_env

    config, algo, timesteps, seed = cfg.config, cfg.algo, cfg.timesteps, cfg.seed
    out, log_dir, action_mode = cfg.out, cfg.log_dir, cfg.action_mode
    n_envs = cfg.n_envs if cfg.n_envs is not None else (64 if cfg.vector else 2)
    duration, norm_reward, subprocess = cfg.duration, cfg.norm_reward, cfg.subprocess
    n_steps, batch_size, learning_rate = cfg.n_steps, cfg.batch_size, cfg.learning_rate
    gamma, eval_freq, n_eval_episodes = cfg.gamma, cfg.eval_freq, cfg.n_eval_episodes
    checkpoint_freq, progress_bar = cfg.checkpoint_freq, cfg.progress_bar
    torch_threads, time_limit, overrides = cfg.torch_threads, cfg.time_limit, cfg.overrides
    vector, action_hold, net_arch, norm_obs = cfg.vector, cfg.action_hold, cfg.net_arch, \
        cfg.norm_obs
    references, reference_kwargs = cfg.references, cfg.reference_kwargs
    time_feature, poi_order, keep, ent_coef = cfg.time_feature, cfg.poi_order, cfg.keep, \
        cfg.ent_coef
    heat_eval_episodes, heat_eval_freq = cfg.heat_eval_episodes, cfg.heat_eval_freq
    heat_eval_seed = cfg.heat_eval_seed
    ov = dict(overrides or {})
    if duration is not None:
        ov["duration"] = float(duration)
    scenario = load_scenario(config, **ov)
    eval_scenario = load_scenario(config, **{k: v for k, v in ov.items() if k != "duration"})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log_dir = Path(log_dir) if log_dir is not None else out
    log_dir.mkdir(parents=True, exist_ok=True)
    if subprocess is None:
        subprocess = n_envs > 1

    n_eval = int(n_eval_episodes)
    eval_seed = int(seed) + 10_000
    eval_seeds = list(range(eval_seed, eval_seed + n_eval))
    ref_costs = (reference_costs(scenario, eval_seeds, list(references), reference_kwargs,
                                 progress=progress_bar) if references else {})
    if vector:
        from .batched import make_batched_vec_env

        venv = make_batched_vec_env(scenario, n_envs, action_mode, action_hold,
                                    time_feature=time_feature, poi_order=poi_order)
        eval_env = make_batched_vec_env(scenario, n_eval, action_mode, action_hold,
                                        time_feature=time_feature, poi_order=poi_order)
    else:
        venv = make_vec_env(scenario, n_envs=n_envs, action_mode=action_mode,
                            subprocess=subprocess)
        eval_env = make_vec_env(scenario, n_envs=n_eval, action_mode=action_mode)
    venv = VecNormalize(venv, norm_obs=norm_obs, norm_reward=norm_reward, clip_obs=10.0,
                        gamma=gamma)
    eval_env = VecNormalize(eval_env, norm_obs=norm_obs, norm_reward=False, training=False,
                            clip_obs=10.0, gamma=gamma)
    slots = venv.num_envs
    n_agents = len(scenario.agent_names)

    policy_kwargs = {"net_arch": list(net_arch)} if net_arch else None
    limiter = time_limit_callback(float(time_limit)) if time_limit is not None else None
    try:
        with process_state(torch_threads):
            if algo == "ppo":
                n_steps = int(n_steps or max(64, 2048 // slots))
                model = PPO("MlpPolicy", venv, n_steps=n_steps,
                            batch_size=int(batch_size or 256), learning_rate=learning_rate,
                            gamma=gamma, gae_lambda=0.95, n_epochs=10, clip_range=0.2,
                            ent_coef=ent_coef, seed=seed, verbose=0, device="cpu",
                            policy_kwargs=policy_kwargs,
                            tensorboard_log=str(log_dir / "tb"))
            else:
                model = SAC("MlpPolicy", venv, batch_size=int(batch_size or 256),
                            learning_rate=learning_rate, gamma=gamma,
                            buffer_size=min(1_000_000, int(timesteps)),
                            learning_starts=min(1000, int(timesteps) // 10), seed=seed,
                            policy_kwargs=policy_kwargs,
                            verbose=0, device="cpu", tensorboard_log=str(log_dir / "tb"))
            callbacks = [
                CheckpointCallback(save_freq=max(1, int(checkpoint_freq) // slots),
                                   save_path=str(log_dir / "checkpoints"), name_prefix=algo,
                                   save_vecnormalize=True),
            ]
            heat_eval = None
            if not heat_eval_episodes:  # the heat cost of training-length episodes
                callbacks.append(heat_cost_eval_callback(
                    eval_env, eval_seed, max(1, int(eval_freq)),
                    scenario.n_steps // int(action_hold), n_agents, scenario.reward_scale,
                    log_dir / "eval"))
            else:
                from .heat_eval import heat_eval_callback

                heat_eval = heat_eval_callback(
                    eval_scenario, log_dir, n_episodes=heat_eval_episodes,
                    eval_freq=max(1, int(heat_eval_freq or eval_freq) // slots),
                    seed=seed + 20_000 if heat_eval_seed is None else heat_eval_seed,
                    action_mode=action_mode, action_hold=action_hold,
                    time_feature=time_feature, duration=None, poi_order=poi_order)
                callbacks.append(heat_eval)
            if progress_bar:
                callbacks.append(progress_callback(int(timesteps)))
            if limiter is not None:
                callbacks.append(limiter)
            stopper = stop_callback(stop)
            callbacks.append(stopper)
            t0 = time.perf_counter()
            raised = None
            try:
                model.learn(total_timesteps=int(timesteps), callback=callbacks,
                            tb_log_name=algo, progress_bar=False)
            except KeyboardInterrupt as err:  # the model so far is saved, then re-raised
                raised = err
            wall = time.perf_counter() - t0
            interrupted = raised is not None or stopper.stopped
            save_outputs(model, venv, out, log_dir, keep=keep, norm_obs=norm_obs)
            last_costs = None
            if not interrupted:  # the last model's own heat cost on the references' seeds
                sync_envs_normalization(venv, eval_env)
                _, last_costs = evaluate_heat_cost(
                    lambda o: model.predict(o, deterministic=True)[0], eval_env, eval_seed,
                    scenario.n_steps // int(action_hold), n_agents, scenario.reward_scale)
    finally:
        venv.close()
        eval_env.close()

    from .wrappers import NormalizedActionParallelEnv

    par = NormalizedActionParallelEnv(scenario, action_mode=action_mode)
    meta = {
        # the settings with the scenario written out: the file alone rebuilds the run
        "train": cfg.model_copy(update={"config": eval_scenario.model_dump(mode="json"),
                                        "overrides": {}}).model_dump(mode="json"),
        "algo": algo,
        "config": str(config) if isinstance(config, (str, Path)) else None,
        "overrides": ov,
        "scenario": scenario.model_dump(mode="json"),
        "action_mode": action_mode,
        "action_maps": {ag: m.to_dict() for ag, m in par.action_maps.items()},
        "observation_shape": list(par.observation_space(par.possible_agents[0]).shape),
        "agents": list(par.possible_agents),
        "timesteps": int(model.num_timesteps),
        "seed": int(seed),
        "n_envs": int(n_envs),
        "n_agents": n_agents,
        "norm_reward": bool(norm_reward),
        "gamma": gamma,
        "learning_rate": learning_rate,
        "n_steps": n_steps if algo == "ppo" else None,
        "time_limit_s": time_limit,
        "vector": bool(vector),
        "action_hold": int(action_hold),
        "net_arch": list(net_arch) if net_arch else None,
        "norm_obs": bool(norm_obs),
        "time_feature": bool(time_feature),
        "poi_order": poi_order,
        "n_pois": scenario.poi_slots,
        "ent_coef": ent_coef,
        "batch_size": int(batch_size or 256),
        "keep": keep,
        "heat_eval": None if heat_eval is None else {
            "episodes": heat_eval.log.n_episodes, "seed": heat_eval.log.seed,
            "duration": eval_scenario.duration, "best_steps": heat_eval.log.best_steps,
            "best_heat_cost_mean": heat_eval.log.best_mean,
            "steps": heat_eval.log.steps, "heat_cost_mean": heat_eval.log.mean},
        # the run stopped early equals the run with --timesteps set to this (PPO)
        "timesteps_updated": int(stopper.completed)
        if model.num_timesteps < int(timesteps) else int(model.num_timesteps),
        "interrupted": interrupted,
        "wall_time_s": wall,
        "eval_seeds": eval_seeds,
        "references": {k: {"mean": float(sum(v) / len(v)), "costs": v}
                       for k, v in ref_costs.items()},
        "last_model_heat_cost": None if last_costs is None else {
            "mean": float(np.mean(last_costs)), "costs": [float(c) for c in last_costs]},
        "env_steps_per_s": model.num_timesteps / max(wall, 1e-9),
    }
    par.close()
    write_text(out / "train_config.json", json.dumps(meta, indent=2))
    if ref_costs:
        write_references(out / "references.json", eval_seeds, ref_costs, scenario.duration)
    if heat_eval is not None:
        from .heat_eval import heat_cost_curve

        heat_cost_curve(heat_eval.log, action_hold, out / "learning_curve.png")
    else:
        learning_curve(log_dir / "eval" / EVALUATIONS, out / "learning_curve.png", ref_costs)
    if raised is not None:
        raise raised
    return out
