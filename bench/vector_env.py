"""Env-steps per second of the batched env (each backend) against the PettingZoo env.

Run: ``.venv/bin/python bench/vector_env.py [--configs ...] [--copies 1 64 256 1024]
[--seconds 3] [--rounds 3] [--profile] [--out FILE]``.

For each packaged config (safety layer on, as shipped) the envs take the same kind of
random Bezier actions (uniform in the action space, drawn before the clock starts): the
PettingZoo env (``heatmon_env.parallel_env``, dict actions, one copy; its default array infos,
and also with ``info_mode="structured"``) and the batched env
(``heatmon_env.vector.BatchHeatMonitoringEnv``, B copies) with each backend: ``numpy``,
``compiled`` (the period compiled to C, copies one after the other) and ``compiled`` with
2 threads. One env-step is one control period of one copy (the N agents of a copy act in
the same env-step). The machine is shared, so the envs are measured interleaved: each of
``--rounds`` rounds runs every env for ``seconds / rounds`` s, the PettingZoo env first;
the ratios are taken against the PettingZoo env of the same rounds, by wall time and by
this process's CPU time (which a loaded machine inflates less; the 2-thread backend's CPU
time counts both threads). Writes ``--out`` (default ``runs/bench/vector_env.json``;
``bench/results/`` holds the reference figures, rewritten only with
``--out bench/results/vector_env.json``);
``--profile`` adds what bounds the default backend at the largest B of ``three_uav_kd1``:
cProfile's top entries, and the CPU time per copy-step of the compiled period (the kernel
of vectors of copies, ``heatmon_env.vector.period_kernel``, with one thread) against the
heats' RK4 alone (the world's per-copy heat integrator compiled and mapped over the
copies). A scenario the batched env refuses is listed with its reason. ``compiled x2``
maps the per-copy compiled period over 2 threads (the kernel runs one thread).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

import heatmon_env
from heatmon_env.compiled import cache_root, compile_library, find_compiler
from heatmon_env.robots import BufferedFunction
from heatmon_env.vector import BatchHeatMonitoringEnv
from heatmon_env.world import build_heat_integrator

# the committed reference figures are bench/results/; a run writes here unless --out
RESULTS = Path("runs") / "bench" / "vector_env.json"
BACKENDS = (("numpy", 1), ("compiled", 1), ("compiled", 2))


class _PettingZoo:
    def __init__(self, config: str, seed: int = 0, info_mode: str = "arrays") -> None:
        self.env = env = heatmon_env.parallel_env(config, info_mode=info_mode)
        env.reset(seed=seed)
        self.agents = list(env.possible_agents)
        sp = env.action_space(self.agents[0])
        rng = np.random.default_rng(seed)
        self.acts = rng.uniform(sp.low, sp.high,
                                size=(512, len(self.agents), sp.shape[0])).astype(np.float32)
        self.k, self.copies = 0, 1

    def step(self) -> None:
        if not self.env.agents:
            self.env.reset()
        a = self.acts[self.k % len(self.acts)]
        self.env.step({ag: a[j] for j, ag in enumerate(self.agents)})
        self.k += 1


class _Batch:
    def __init__(self, config: str, n_copies: int, backend: str, threads: int,
                 seed: int = 0) -> None:
        self.env = env = BatchHeatMonitoringEnv(config, n_copies, backend=backend,
                                                threads=threads)
        env.seed(seed)
        env.reset()
        sp = env.action_space
        rng = np.random.default_rng(seed)
        self.acts = rng.uniform(sp.low, sp.high,
                                size=(8, env.num_slots, sp.shape[0])).astype(np.float32)
        env.step(self.acts[0])  # first-use builds outside the clock
        self.k, self.copies = 1, n_copies

    def step(self) -> None:
        self.env.step(self.acts[self.k % len(self.acts)])
        self.k += 1


def _run(env, seconds: float, clock: dict) -> None:
    """Step ``env`` for ``seconds`` (at least 2 steps); add periods, wall and CPU time."""
    steps, t0, c0 = 0, time.perf_counter(), time.process_time()
    while steps < 2 or time.perf_counter() - t0 < seconds:
        env.step()
        steps += 1
    clock["steps"] += steps * env.copies
    clock["wall"] += time.perf_counter() - t0
    clock["cpu"] += time.process_time() - c0


def measure(config: str, n_copies: int, seconds: float, rounds: int) -> list[dict]:
    """One row per backend: env-steps/s by wall and CPU time, the PettingZoo env's of the
    same rounds, ratios, scalar-path periods."""
    try:
        BatchHeatMonitoringEnv(config, 1, backend="numpy")
    except ValueError as err:  # a scenario the batched env refuses, with its reason
        return [{"config": config, "B": n_copies, "refused": str(err)}]
    envs = {"pettingzoo": _PettingZoo(config),
            "pettingzoo_structured": _PettingZoo(config, info_mode="structured")}
    for backend, threads in BACKENDS:
        if backend == "compiled" and find_compiler() is None:
            continue
        envs[f"{backend}x{threads}"] = _Batch(config, n_copies, backend, threads)
    clocks = {k: {"steps": 0, "wall": 0.0, "cpu": 0.0} for k in envs}
    for _ in range(rounds):
        for k, env in envs.items():
            _run(env, seconds / rounds, clocks[k])
    pz = clocks.pop("pettingzoo")
    pz_wall, pz_cpu = pz["steps"] / pz["wall"], pz["steps"] / pz["cpu"]
    pzs = clocks.pop("pettingzoo_structured")
    pzs_wall = pzs["steps"] / pzs["wall"]
    rows = []
    for k, c in clocks.items():
        w = envs[k].env.world
        wall, cpu = c["steps"] / c["wall"], c["steps"] / c["cpu"]
        rows.append({"config": config, "B": n_copies, "backend": w.backend,
                     "threads": int(k.split("x")[1]), "env_steps": c["steps"],
                     "env_steps_per_s": wall, "env_steps_per_cpu_s": cpu,
                     "pettingzoo_env_steps_per_s": pz_wall,
                     "pettingzoo_env_steps_per_cpu_s": pz_cpu,
                     "ratio": wall / pz_wall, "ratio_cpu": cpu / pz_cpu,
                     "pettingzoo_structured_env_steps_per_s": pzs_wall,
                     "ratio_structured": wall / pzs_wall,
                     "compiled_form": w.compiled_form,
                     "scalar_periods": w.scalar_periods,
                     "coupled_periods": w.coupled_periods,
                     "periods": w.scalar_periods + w.batch_periods})
    return rows


def _heat_alone(env: BatchHeatMonitoringEnv) -> float:
    """CPU µs per copy of the world's heat integrator compiled like the period, mapped
    over the copies, at positions spread over the area."""
    w = env.world
    f = build_heat_integrator(w.m, w.n, w.n_sub, w.dt)
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("heat_period.c", {"with_header": False})
        gen.add(f)
        src = Path(gen.generate(tmp + os.sep)).read_text()
    lib = compile_library("bench_heat", {"heat_period.c": src}, ["-fno-semantic-interposition"],
                          cache_root() / "vector", find_compiler())
    B = w.B
    fm = BufferedFunction(ca.external(f.name(), str(lib)).map(B))
    z = fm.args[0].reshape(B, -1)
    n_pos = 2 * w.n * (2 * w.n_sub + 1)
    rng = np.random.default_rng(0)
    area = np.array([env.scenario.area.lx, env.scenario.area.ly])
    z[:, :w.m] = w.xi
    z[:, w.m:w.m + n_pos] = (rng.uniform(0, 1, (B, n_pos // 2, 2)) * area).reshape(B, -1)
    z[:, w.m + n_pos:] = w._mapped.z[:, w.m + 18 * w.n:]
    fm()
    c0 = time.process_time()
    for _ in range(5):
        fm()
    return (time.process_time() - c0) / 5 / B * 1e6


def profile_batch(config: str, n_copies: int, seconds: float, top: int = 15) -> dict:
    env = _Batch(config, n_copies, "auto", 1)
    prof = cProfile.Profile()
    prof.enable()
    _run(env, seconds, {"steps": 0, "wall": 0.0, "cpu": 0.0})
    prof.disable()
    s = io.StringIO()
    st = pstats.Stats(prof, stream=s)
    st.sort_stats("tottime").print_stats(top)
    text = s.getvalue()
    for prefix in (str(Path(__file__).resolve().parent.parent) + os.sep, sys.prefix + os.sep):
        text = text.replace(prefix, "")  # paths relative to the checkout / environment
    total = st.total_tt
    share = {}  # cumulative share of the run per function of the batch
    for (file, _, name), (_, _, _, cum, _) in st.stats.items():
        if file.endswith(("batch.py", "env.py")) and name in (
                "_period_compiled", "_period", "_scalar_period", "observe", "_control_points"):
            share[name] = share.get(name, 0.0) + cum / total
    out = {"backend": env.env.world.backend, "cprofile": text, "cumulative_share": share}
    w = env.env.world
    out["compiled_form"] = w.compiled_form
    if w.compiled_form == "kernel":
        out["kernel_isa"] = w._mapped.library.isa
        out["kernel_vector_math"] = w._mapped.library.simd
    if w.backend == "compiled":
        c0 = time.process_time()
        for _ in range(5):
            w._mapped()
        out["period_cpu_us_per_copy"] = (time.process_time() - c0) / 5 / n_copies * 1e6
        out["heat_alone_cpu_us_per_copy"] = _heat_alone(env.env)
        c0, steps = time.process_time(), 0
        while time.process_time() - c0 < seconds / 3:
            env.step()
            steps += 1
        out["env_step_cpu_us_per_copy"] = (time.process_time() - c0) / steps / n_copies * 1e6
    pz = _PettingZoo(config)
    f = pz.env.world._period
    c0 = time.process_time()
    for _ in range(200):
        f()
    out["pettingzoo_period_cpu_us"] = (time.process_time() - c0) / 200 * 1e6
    c0, steps = time.process_time(), 0
    while time.process_time() - c0 < seconds / 3:
        pz.step()
        steps += 1
    out["pettingzoo_step_cpu_us"] = (time.process_time() - c0) / steps * 1e6
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", nargs="+",
                    default=["single_uav", "three_uav_kd1", "campaign_scenario"])
    ap.add_argument("--copies", nargs="+", type=int, default=[1, 64, 256, 1024])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    rows = []
    print(f"{'config':<18} {'B':>5} {'backend':<11} {'env-steps/s':>12} {'PettingZoo':>11}"
          f" {'ratio':>7} {'ratio cpu':>9} {'scalar periods':>15}")
    load0 = os.getloadavg()
    for cfg in args.configs:
        for b in args.copies:
            for r in measure(cfg, b, args.seconds, args.rounds):
                rows.append(r)
                if "refused" in r:
                    print(f"{cfg:<18} {b:>5} refused: {r['refused']}", flush=True)
                    continue
                print(f"{cfg:<18} {b:>5} {r['backend'] + ' x' + str(r['threads']):<11}"
                      f" {r['env_steps_per_s']:>12.0f} {r['pettingzoo_env_steps_per_s']:>11.0f}"
                      f" {r['ratio']:>7.1f} {r['ratio_cpu']:>9.1f}"
                      f" {r['scalar_periods']:>8} of {r['periods']}", flush=True)
    cmd = sys.argv[1:] if argv is None else argv
    out = {"command": ".venv/bin/python bench/vector_env.py " + " ".join(cmd),
           "load_average_start": load0, "load_average_end": os.getloadavg(),
           "cpu_count": os.cpu_count(), "results": rows}
    if args.profile:
        cfg = "three_uav_kd1" if "three_uav_kd1" in args.configs else args.configs[0]
        out["profile"] = profile_batch(cfg, max(args.copies), args.seconds)
        print(out["profile"]["cprofile"])
        print({k: v for k, v in out["profile"].items() if k != "cprofile"})
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
