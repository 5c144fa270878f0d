"""CPU per control period of the PettingZoo env against the team size N.

Run: ``.venv/bin/python bench/team_scale.py [--n 3 10 20 50] [--periods 20] [--out FILE]``.

The case: ``three_uav_kd1`` widened to 10 m x 10 m, 20 POIs on a grid, N UAVs on a grid
of starts (2 m apart at most; ``sigma_min`` raised to what the heats' RK4 needs when N
is large: 0.144 at N = 50), the safety layer on (collision and boundary rows), velocity
actions drawn at random within the robots' limits. For each N, in one process: the CPU
time (``time.process_time`` plus the compiler's, ``RUSAGE_CHILDREN``) and the peak
resident memory growth of building the env, ``reset`` and ``--periods`` periods, then
the CPU per period and the real-time factor (``control_dt`` over CPU per period; >= 1 is
real time). Writes ``--out`` (default ``runs/bench/team_scale.json``). Run one N per
process for its peak memory (the growth is measured from the process's earlier peak).

Measured (one N per process, CPU time on a shared machine under load; ``docs/architecture.md``,
"Scale"): N = 3 (fused period), 0.28 s for build, reset and 20 periods, 1.9 ms per period;
N = 10, 20, 50 (the neighbour period), 0.26 / 0.34 / 1.0 s and 9.3 / 11 / 23-34 ms per period
(x 5.4 / 4.5 / 1.5-2.2 real time), peak memory growth 6 / 8 / 63 MB. Before the neighbour period
and the looped physics steps: N = 10, 26.2 s and 48 ms per period; N = 20 had not finished
building after 345 s of CPU (4.7 GB resident).
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np

from heatmon_env import heatmon_v0
from heatmon_env.config_files import packaged_config, read_yaml_mapping
from heatmon_env.scenario import ScenarioError

RESULTS = Path("runs") / "bench" / "team_scale.json"
SIDE = 10.0


def scenario(n: int, m: int = 20) -> dict:
    """``three_uav_kd1`` with ``n`` UAVs and ``m`` POIs on a 10 m x 10 m area."""
    d = read_yaml_mapping(packaged_config("three_uav_kd1", ScenarioError), ScenarioError)
    k = int(np.ceil(np.sqrt(n)))
    gap = min(2.0, (SIDE - 1.0) / max(k - 1, 1))
    starts = [[0.5 + gap * (j % k), 0.5 + gap * (j // k), 1.0] for j in range(n)]
    g = int(np.ceil(np.sqrt(m)))
    pois = [[1.0 + 8.0 * (i % g) / max(g - 1, 1), 1.0 + 8.0 * (i // g) / max(g - 1, 1)]
            for i in range(m)]
    robot = d["robots"][0]
    # the heats' RK4 at physics_dt needs N dt / (2 pi sigma_min^2) <= 2 (the schema's check)
    d["heat"]["sigma_min"] = max(d["heat"]["sigma_min"],
                                 round(1.02 * np.sqrt(n * d["physics_dt"] / (4 * np.pi)), 3))
    d.update(name=f"team_{n}", area={"lx": SIDE, "ly": SIDE, "lz": 3.0},
             pois={"positions": pois, "xi0": 5.0},
             robots=[{**robot, "name": f"uav_{j}", "start": s} for j, s in enumerate(starts)])
    return d


def cpu() -> float:
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def measure(n: int, periods: int, seed: int = 0) -> dict:
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = cpu()
    env = heatmon_v0.parallel_env(scenario(n), action_mode="velocity")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    hi = np.stack([env.action_space(a).high for a in env.agents])
    t1 = None
    for k in range(periods):
        if k == 1:
            t1 = cpu()  # the first period builds what it needs
        env.step(dict(zip(env.agents, rng.uniform(-hi, hi))))
    t2 = cpu()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    per = (t2 - t1) / max(periods - 1, 1)
    st = env.world.safety.stats
    return {"n": n, "build_reset_periods_cpu_s": t2 - t0, "cpu_per_period_s": per,
            "real_time_factor": env.scenario.control_dt / per,
            "peak_rss_growth_mb": (rss - rss0) / 1024, "period": env.world.backend,
            "solves": st.solves, "coupled_solves": st.coupled_solves,
            "failures": st.failures, "violations": dict(st.violations)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[3, 10, 20, 50])
    ap.add_argument("--periods", type=int, default=20)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    rows = []
    print(f"{'N':>4s} {'build+reset+periods':>20s} {'CPU/period':>11s} {'x real time':>11s}"
          f" {'peak MB':>8s}  period")
    for n in args.n:
        r = measure(n, args.periods)
        rows.append(r)
        print(f"{n:4d} {r['build_reset_periods_cpu_s']:18.2f} s {r['cpu_per_period_s'] * 1e3:8.2f} ms"
              f" {r['real_time_factor']:11.2f} {r['peak_rss_growth_mb']:8.0f}  {r['period']}"
              f"  violations {r['violations']}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"periods": args.periods, "rows": rows}, indent=2))
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
