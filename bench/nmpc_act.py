"""What ``NMPCPolicy.act`` spends above its solver call, per agent and control period.

A closed loop of a packaged scenario (``three_uav_kd1`` and ``single_uav`` by default) runs
in process with the default NMPC (``rti``, lean statistics unless ``--stats full``). Every
``act`` is timed by the CPU time of its thread (``thread_time``, not disturbed by other
jobs' load), and so is each compiled call inside it. Compiled, the act makes one call,
``nmpc_act`` (``agents.nmpc.act_c``: parameters, start, every fourth period the candidates'
scoring, the real-time iteration, the curve), which times its real-time iteration (the
solve) and its scoring (the scorer) by the thread's CPU clock when asked (its ``ctrl``
input). Reported per agent and period: the
act's CPU time, the compiled call's, the Python around it, the solve's, the scorer's
(averaged over all periods) and the rest (the act minus the solve and the scorer: the
Python work and the C call's parameter, candidate and curve assembly), with the rest as a fraction of the solver's work under both
readings of "the solver call": the real-time iteration and the scorer together
(``rest / (solve + scorer)``), or the real-time iteration alone with the scorer counted
as overhead (``(rest + scorer) / solve``). Timed apart, as parts of the rest: the stall
monitor's update (``agents.deadlock``) and the building of the infos an act's read
triggers (the env's work: none unless a key outside ``heatmon_env.info_lazy.QUICK_KEYS``
is read). Without the compiled act (the numpy path), the solve and the scorer are the
calls the act makes.

Run from the repository root::

    .venv/bin/python bench/nmpc_act.py                      # about 30 s of CPU
    .venv/bin/python bench/nmpc_act.py --stats full --duration 30

Prints a markdown table and writes ``runs/bench/nmpc_act.json`` (``--out`` elsewhere;
``bench/results/nmpc_act.json`` is the reference).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import heatmon_env
from agents.base import make_policy
from agents.nmpc.calls import BufferedCall
from agents.nmpc.warm_start import N_CANDIDATES
from heatmon_env.info_lazy import StepInfos

RESULTS = "runs/bench/nmpc_act.json"


class _Timed(BufferedCall):
    """A :class:`BufferedCall` whose calls add their thread CPU time to ``total``."""

    def __init__(self, call: BufferedCall) -> None:  # a proxy: the bound arrays are the call's
        self.call = call
        self.function, self.args, self.res = call.function, call.args, call.res
        self.names_in, self.names_out = call.names_in, call.names_out
        self._buf = call._buf
        self.total = 0.0
        self.count = 0

    def __call__(self) -> None:
        c = time.thread_time()
        self.call()
        self.total += time.thread_time() - c
        self.count += 1


def closed_loop(config: str, duration: float, stats: str, warmup: int = 20) -> dict:
    """CPU time of the acts of one closed loop, split as described in the module doc."""
    env = heatmon_env.parallel_env(config, duration=duration)
    team = make_policy("nmpc", env.possible_agents, **({} if stats == "default" else
                                                       {"stats": stats}))
    obs, infos = env.reset(seed=0)
    team.reset(env, seed=0)
    pols = list(team.policies.values())
    for _ in range(warmup):  # every buffered call made, caches warm
        obs, _r, _te, _tr, infos = env.step(team.act(obs, infos))
    timed: list[_Timed] = []
    for pol in pols:
        for key, call in list(pol._calls.items()):
            if call is not None and key[1] in ("rti", "scorer", "score", "solver", "terms"):
                pol._calls[key] = t = _Timed(call)
                timed.append(t)
                if getattr(pol, "_rti_call", None) is call:  # the act's own binding
                    pol._rti_call = t
    monitor = [0.0]
    for pol in pols:  # the stall monitor's update, timed apart (agents.deadlock's work)
        upd = pol._monitor.update

        def timed_update(*a, _upd=upd, **k):
            c = time.thread_time()
            try:
                return _upd(*a, **k)
            finally:
                monitor[0] += time.thread_time() - c

        pol._monitor.update = timed_update
    built = [0.0]  # the infos' building, whoever triggers it (inside an act here)
    base = env.unwrapped
    convert, build = base._array_infos, StepInfos._build

    def cpu_timed(fn):
        def run(*a, **k):
            c = time.thread_time()
            try:
                return fn(*a, **k)
            finally:
                built[0] += time.thread_time() - c
        return run

    base._array_infos = cpu_timed(convert)
    StepInfos._build = cpu_timed(build)
    fused = [pol for pol in pols if getattr(pol, "_act_call", None) is not None]
    for pol in fused:  # the act's one compiled call (agents.nmpc.act_c), its sub-calls timed
        pol._act_call = t = _Timed(pol._act_call)
        t.args[9][N_CANDIDATES] = 1.0
        timed.append(t)
    inner = np.zeros(2)  # the compiled act's real-time iteration and scoring, CPU [s]
    acts = 0.0
    periods = 0
    while env.agents:
        c = time.thread_time()
        actions = team.act(obs, infos)
        acts += time.thread_time() - c
        periods += 1
        for pol in fused:
            inner += pol._act_call.res[9]
        obs, _r, _te, _tr, infos = env.step(actions)
    base._array_infos, StepInfos._build = convert, build
    n = len(pols)
    per = 1e6 / (periods * n)  # s -> us per agent and period
    by = {"solve": 0.0, "scorer": 0.0, "terms": 0.0, "act_call": 0.0}
    for t in timed:
        name = t.call.function.name()
        by["scorer" if name in ("nmpc_fg_map", "nmpc_score") else "terms" if "terms" in name
           else "act_call" if name == "nmpc_act" else "solve"] += t.total * per
    act_call = by["act_call"]
    if fused:  # the compiled act's solve and scoring, timed inside it
        by["solve"] += inner[0] * per
        by["scorer"] += inner[1] * per
    solve, scorer, terms = by["solve"], by["scorer"], by["terms"]
    act = acts * per
    rest = act - solve - scorer - terms
    mon = monitor[0] * per
    level = getattr(pols[0], "stats_level", "full (no levels)")  # the level the policy ran
    return {"config": config, "agents": n, "periods": periods, "stats": level,
            "fused": bool(fused), "act_us": act, "act_call_us": act_call,
            "python_us": act - act_call - (0.0 if fused else solve + scorer + terms),
            "solve_us": solve, "scorer_us": scorer, "terms_us": terms,
            "rest_us": rest, "monitor_us": mon, "infos_us": built[0] * per,
            "rest_over_solve_and_scorer": rest / (solve + scorer),
            "rest_and_scorer_over_solve": (rest + scorer) / solve,
            "rest_over_solve": rest / solve,
            "rest_without_monitor_over_solve": (rest - mon) / solve,
            "failures": sum(p.stats().failures for p in pols)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", default="three_uav_kd1,single_uav")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per loop")
    ap.add_argument("--stats", default="default", choices=["lean", "full", "default"],
                    help="the policy's statistics level (default: the policy's own default)")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    rows = [closed_loop(c, args.duration, args.stats) for c in args.configs.split(",")]
    print("| config | agents | stats | act µs | compiled act call µs | Python µs | solve µs |"
          " scorer µs | cost terms µs | rest µs | of it stall monitor µs |"
          " of it infos built µs | rest / (solve + scorer) | (rest + scorer) / solve |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['config']} | {r['agents']} | {r['stats']} | {r['act_us']:.0f} |"
              f" {r['act_call_us']:.0f} | {r['python_us']:.0f} |"
              f" {r['solve_us']:.0f} | {r['scorer_us']:.0f} | {r['terms_us']:.0f} |"
              f" {r['rest_us']:.0f} | {r['monitor_us']:.0f} | {r['infos_us']:.0f} |"
              f" {100 * r['rest_over_solve_and_scorer']:.0f} % |"
              f" {100 * r['rest_and_scorer_over_solve']:.0f} % |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "cpu_info": _cpu()}, indent=2))
    return 0


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


if __name__ == "__main__":
    raise SystemExit(main())
