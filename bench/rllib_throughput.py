"""Env-steps per second of RLlib's sampling on the batched env against its PettingZoo wrapper.

Run: ``.venv/bin/python bench/rllib_throughput.py [--config three_uav_kd1] [--copies 256]
[--seconds 6] [--rounds 3] [--out FILE]`` (needs the ``rllib`` extra; without it the bench
says so and exits 0).

Both are RLlib 2.60's new-API-stack env runners sampling with exploration, the PPO module of
the same size (64, 64), in this process (no Ray cluster: what one env runner does):

* ``batched``: ``SingleAgentEnvRunner`` over :class:`agents.rl.rllib.RLlibBatchedEnv`
  (``gym_env_vectorize_mode="vector_entry_point"``), B copies, one slot per agent;
* ``pettingzoo``: ``MultiAgentEnvRunner`` over ``ParallelPettingZooEnv(heatmon_v0.parallel_env)``,
  one copy, one shared module for every agent.

One env-step is one control period of one copy (its N agents act in the same env-step), so
the batched runner's count is its slot steps over N. The machine is shared, so the runners
are measured interleaved by this process's CPU time (torch on one thread): each of
``--rounds`` rounds samples each runner for ``seconds / rounds`` s of CPU; the ratio is
taken over the same rounds. Writes ``--out`` (default ``runs/bench/rllib_throughput.json``;
``bench/results/rllib_throughput.json`` holds the reference figures of docs/learned.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

RESULTS = "runs/bench/rllib_throughput.json"


def _runners(config: str, n_copies: int, duration: float | None):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    from agents.rl.rllib import RLlibBatchedEnv, pettingzoo_env
    from heatmon_env.scenario import load_scenario

    over = {} if duration is None else {"duration": duration}
    n = len(load_scenario(config, **over).robots)
    env_config = {"scenario": config, "action_mode": "velocity", "overrides": over}
    model = DefaultModelConfig(fcnet_hiddens=[64, 64], fcnet_activation="tanh")
    batched = (PPOConfig().environment(RLlibBatchedEnv, env_config=env_config)
               .env_runners(num_env_runners=0, num_envs_per_env_runner=n_copies * n,
                            gym_env_vectorize_mode="vector_entry_point")
               .rl_module(model_config=model).debugging(seed=0, log_level="ERROR"))
    pz = (PPOConfig().environment(pettingzoo_env, env_config=env_config)
          .multi_agent(policies={"shared"}, policy_mapping_fn=_shared)
          .env_runners(num_env_runners=0, num_envs_per_env_runner=1)
          .rl_module(model_config=model).debugging(seed=0, log_level="ERROR"))
    return n, {"batched": (SingleAgentEnvRunner(config=batched), n_copies * n * 10, n),
               "pettingzoo": (MultiAgentEnvRunner(config=pz), 50, 1)}


def _shared(agent_id, *args, **kwargs) -> str:
    return "shared"


def _steps(episodes) -> int:
    """Env steps (one per control period of one copy) in the runner's slot count."""
    return sum(e.env_steps() if hasattr(e, "env_steps") else len(e) for e in episodes)


def measure(config: str, n_copies: int, seconds: float, rounds: int,
            duration: float | None = None) -> dict:
    n, runners = _runners(config, n_copies, duration)
    clocks = {k: {"slot_steps": 0, "cpu": 0.0, "wall": 0.0} for k in runners}
    for runner, chunk, _ in runners.values():
        runner.sample(num_timesteps=chunk, explore=True)  # first-use builds off the clock
    for _ in range(rounds):
        for k, (runner, chunk, _) in runners.items():
            c0, t0 = time.process_time(), time.perf_counter()
            while time.process_time() - c0 < seconds / rounds:
                clocks[k]["slot_steps"] += _steps(runner.sample(num_timesteps=chunk,
                                                                explore=True))
            clocks[k]["cpu"] += time.process_time() - c0
            clocks[k]["wall"] += time.perf_counter() - t0
    rows = {}
    for k, c in clocks.items():
        per = runners[k][2]  # slots per env step
        rows[k] = {"env_steps": c["slot_steps"] // per, "cpu_s": round(c["cpu"], 3),
                   "env_steps_per_cpu_s": c["slot_steps"] / per / c["cpu"],
                   "env_steps_per_wall_s": c["slot_steps"] / per / c["wall"]}
    for runner, _, _ in runners.values():
        runner.stop()
    ratio = rows["batched"]["env_steps_per_cpu_s"] / rows["pettingzoo"]["env_steps_per_cpu_s"]
    return {"config": config, "n_agents": n, "copies": n_copies, "rounds": rounds,
            "runners": rows, "ratio_cpu": ratio}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="three_uav_kd1")
    p.add_argument("--copies", type=int, default=256, help="B, copies in the batched runner")
    p.add_argument("--duration", type=float, default=None, help="episode length [s]")
    p.add_argument("--seconds", type=float, default=6.0, help="CPU seconds per runner")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--out", default=RESULTS)
    args = p.parse_args(argv)
    if args.copies < 1 or args.rounds < 1 or not args.seconds > 0:
        p.error("--copies and --rounds must be >= 1 and --seconds > 0")
    try:
        import ray.rllib  # noqa: F401
        import torch
    except ModuleNotFoundError as err:
        print(f"rllib_throughput: skipped, {err.name} is not installed (the rllib extra:"
              " pip install 'heatmon[rllib]')")
        return 0
    torch.set_num_threads(1)
    logging.getLogger("ray").setLevel(logging.ERROR)
    res = measure(args.config, args.copies, args.seconds, args.rounds, args.duration)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    for k, r in res["runners"].items():
        print(f"{k:10s} {r['env_steps']:8d} env steps in {r['cpu_s']:.1f} s CPU:"
              f" {r['env_steps_per_cpu_s']:8.0f} env-steps/s")
    print(f"batched / PettingZoo wrapper (CPU time, B = {args.copies}, {args.config}):"
          f" {res['ratio_cpu']:.1f}x; written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
