"""Env-steps per CPU-second with random actions, beside mpe2's simple_spread.

Run: ``.venv/bin/python bench/env_throughput.py [--steps 3000] [--repeats 3] [--out FILE]``.

Measures heatmon's parallel env on ``three_uav_kd1`` (default infos, structured infos,
and its period interpreted: ``backend="vm"``), with 1 and 3 UAVs, safety layer on and off
(random Bezier actions inside the area), and mpe2's ``simple_spread`` (N = 3, continuous
actions; ``simple_spread_v4`` from mpe2 1.2, ``simple_spread_v3`` before) in the same
process, interleaved, best of ``--repeats``, in steps per second of the process's CPU
time (``time.process_time``: other load on the machine does not count). Each env first
runs ``--warmup`` steps (by default past the hundred periods after which the world turns
to its compiled period). Writes ``--out`` (default
``runs/bench/env_throughput.json``; ``bench/results/`` holds the reference figures,
rewritten only with ``--out bench/results/env_throughput.json``), with the safety
layer's counters: QPs solved, and how many of them needed OSQP rather than the exact
per-robot solution.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from heatmon_env import heatmon_v0

# the committed reference figures are bench/results/; a run writes here unless --out
RESULTS = Path("runs") / "bench" / "env_throughput.json"


def _scenario(n: int, safety: bool) -> dict:
    starts = [[1.0, 1.0, 1.0], [3.0, 3.0, 1.0], [5.0, 1.5, 1.0]]
    return {
        "name": f"bench_{n}uav",
        "area": {"lx": 6.0, "ly": 6.0, "lz": 3.0},
        "duration": 1e6,
        "pois": {"random": {"count": 5, "region": [[1, 5], [1, 5]], "xi0": [0, 10]}},
        "robots": [{"kind": "uav", "start": starts[j], "safety": {"enabled": safety}}
                   for j in range(n)],
    }


def _simple_spread():
    """mpe2's simple_spread module of the installed release: (its name, the module)."""
    import importlib

    for name in ("simple_spread_v4", "simple_spread_v3"):  # v4 from mpe2 1.2
        try:
            return name, importlib.import_module(f"mpe2.{name}")
        except ModuleNotFoundError:
            continue
    raise SystemExit("bench/env_throughput.py: mpe2 has no simple_spread_v4 or v3")


def time_env(env, steps: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    agents = list(env.agents)
    spaces = {a: env.action_space(a) for a in agents}
    for i, a in enumerate(agents):
        spaces[a].seed(seed + i)
    acts = [{a: spaces[a].sample() for a in agents} for _ in range(steps)]
    t0 = time.process_time()
    for k in range(steps):
        if not env.agents:  # an episode ended (the packaged scenarios): the next one
            env.reset()
        env.step(acts[k])
    return steps / (time.process_time() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=150, help="steps before timing")
    ap.add_argument("--out", type=Path, default=RESULTS, help="results JSON")
    args = ap.parse_args()
    name, spread = _simple_spread()
    ref_name = f"mpe2 {name} N=3"
    cases = {ref_name: lambda: spread.parallel_env(N=3, continuous_actions=True,
                                                   max_cycles=10**9)}
    cases["heatmon three_uav_kd1"] = lambda: heatmon_v0.parallel_env("three_uav_kd1")
    cases["heatmon three_uav_kd1 structured infos"] = lambda: heatmon_v0.parallel_env(
        "three_uav_kd1", info_mode="structured")
    cases["heatmon three_uav_kd1 interpreted (vm)"] = lambda: heatmon_v0.parallel_env(
        "three_uav_kd1", backend="vm")
    for n in (1, 3):
        for safety in (True, False):
            cases[f"heatmon {n} UAV safety {'on' if safety else 'off'}"] = (
                lambda n=n, s=safety: heatmon_v0.parallel_env(_scenario(n, s)))
    best = {k: 0.0 for k in cases}
    envs = {k: make() for k, make in cases.items()}
    for env in envs.values():
        time_env(env, args.warmup, seed=99)
    for r in range(args.repeats):
        for k, env in envs.items():
            best[k] = max(best[k], time_env(env, args.steps, seed=r))
    qp = {k: {"solves": env.world.safety.stats.solves,
              "osqp_solves": env.world.safety.stats.osqp_solves,
              "failures": env.world.safety.stats.failures}
          for k, env in envs.items() if k.startswith("heatmon") and "safety on" in k}
    ref = best[ref_name]
    print(f"{'case':44s} {'steps/CPU-s':>11s} {'vs mpe2':>8s}  period")
    for k, v in best.items():
        kind = getattr(getattr(envs[k], "world", None), "backend", "")
        print(f"{k:44s} {v:11.0f} {v / ref:8.2f}x  {kind}")
    out = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"steps": args.steps, "repeats": args.repeats,
                               "clock": "process_time", "steps_per_cpu_s": best,
                               "safety_qp_last_repeat": qp}, indent=2))
    print(f"written {out}")


if __name__ == "__main__":
    main()
