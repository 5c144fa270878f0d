"""The price of decentralisation: the decentralised NMPC against the centralised one
(agents.central), the PTF and a learned team (``--learned PATH``); and the horizon study.
Writes docs/central.md and its results.json, and the headline tables into the marked
section of docs/decentralised.md (``--decentralised-doc``).

Runs (seed 0; every controller meets the same scenarios, paired):

* Sec. V-C, ``three_uav_kd1`` and ``three_uav_kd0``: decentralised NMPC, centralised
  NMPC, PTF and the learned policy of ``--learned`` (``--vc-duration``);
* the horizon study: both V-C configs, both NMPCs, T_f in ``--horizons``
  (``--horizon-duration``; the prediction step stays the control period);
* ``--replicates`` random three-UAV scenarios per M in {5, 7, 9}: the Sec. VII map
  (6 m x 6 m, POIs uniform in [1, 5]^2, xi_0 uniform in [0, 10], K_d = 1, rho = 0.4 m)
  with the V-C robots started at (3, 2), (3, 3), (3, 4); replicate r of level M draws
  from ``SeedSequence([BASE_SEED, M, r])`` (``--random-duration``); the same controllers
  as V-C.

The price of decentralisation of a metric is the decentralised value over the
centralised one on the same scenario; the table gives its geometric mean over the
scenarios with a 95 % bootstrap interval (paired, resampling scenarios), and for each
controller the mean metric with a 95 % t interval.

Usage::

    python scripts/central_study.py --out docs/central.md --workers 2 --learned models/ppo_team3

``--resume`` keeps the runs of an earlier call (``docs/central.runs.jsonl``, written as
the runs finish) and makes only the missing ones (a learned model added later: only its
runs); ``--report-only`` writes the page from the runs there.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import central_learned
import numpy as np

BASE_SEED = 3112
CONTROLLERS = ("nmpc", "central", "ptf")
NAMES = {"nmpc": "decentralised NMPC", "central": "centralised NMPC", "ptf": "PTF"}
METRICS = ("heat_cost", "T_f", "T_n", "T_o", "V")
#: the section of docs/decentralised.md this script writes
BEGIN = "<!-- central_study.py: price of decentralisation (generated) -->"
END = "<!-- central_study.py: end -->"
STARTS = ((3.0, 2.0, 1.0), (3.0, 3.0, 1.0), (3.0, 4.0, 1.0))


@functools.lru_cache(maxsize=1)
def _maps() -> str:
    """The V-C team and the campaign map as JSON (loaded once: a load reads every config)."""
    from heatmon_env.scenario import load_scenario

    return json.dumps([load_scenario(n).model_dump(mode="json", exclude_none=True)
                       for n in ("three_uav_kd1", "campaign_scenario")])


def random_team_scenario(m: int, r: int) -> dict[str, Any]:
    """Replicate ``r`` of the three-UAV campaign map with ``m`` random POIs."""
    team, base = json.loads(_maps())
    rng = np.random.default_rng(np.random.SeedSequence([BASE_SEED, m, r]))
    base["name"] = f"team_M{m}_r{r}"
    base["pois"] = {"positions": rng.uniform(1.0, 5.0, (m, 2)).round(6).tolist(),
                    "xi0": rng.uniform(0.0, 10.0, m).round(6).tolist()}
    base["safety_distance"] = team["safety_distance"]
    base["robots"] = [{**rb, "start": list(s)} for rb, s in zip(team["robots"], STARTS)]
    return base


def controllers(args: argparse.Namespace) -> tuple[str, ...]:
    """The controllers of the V-C and random runs: the three, then the learned one."""
    return CONTROLLERS + ((f"learned:{args.learned}",) if args.learned else ())


def name(policy: str) -> str:
    """The table name of a controller (``learned:PATH`` as ``learned (`PATH`)``)."""
    if policy.startswith("learned:"):
        return f"learned (`{policy.removeprefix('learned:')}`)"
    return NAMES[policy]


def run(task: tuple[str, str, Any, str, float, float | None]) -> dict[str, Any]:
    """One rollout and its metrics."""
    from heatmon import simulate
    from heatmon.trajectory import trajectory_metrics

    group, name, scenario, policy, duration, horizon = task
    kw = {} if horizon is None else {"horizon": horizon}
    c0 = time.process_time()
    try:
        tr = simulate(scenario, policy, duration=duration, seed=0, **kw)
    except Exception as err:  # noqa: BLE001  (reported, e.g. a model of another shape)
        return {"group": group, "scenario": name, "policy": policy, "horizon": horizon,
                "error": f"{type(err).__name__}: {err}"[:300]}
    m = trajectory_metrics(tr)
    st = tr.policy_stats[tr.agents[0]]
    cpu = list(st.solve_cpu_time)
    return {"group": group, "scenario": name, "policy": policy, "horizon": horizon,
            "duration": duration, "heat_cost": float(np.sum(tr.cost)), "T_f": m.T_f,
            "T_n": m.T_n, "T_o": m.T_o, "V": m.V, "failures": int(st.failures),
            "solve_cpu_median": float(np.median(cpu)) if cpu else None,
            "cpu_time": time.process_time() - c0}


def _key(group: str, name: str, policy: str, duration: float, horizon: float | None) -> str:
    return f"{group}|{name}|{policy}|{duration:g}|{horizon}"


def tasks(args: argparse.Namespace) -> list[tuple[str, str, Any, str, float, float | None]]:
    out = []
    for sc in ("three_uav_kd1", "three_uav_kd0"):
        out += [("V-C", sc, sc, pol, args.vc_duration, None) for pol in controllers(args)]
        out += [("horizon", sc, sc, pol, args.horizon_duration, h)
                for h in args.horizons for pol in ("nmpc", "central")]
    for m in (5, 7, 9):
        for r in range(args.replicates):
            sc = random_team_scenario(m, r)
            out += [("random", sc["name"], sc, pol, args.random_duration, None)
                    for pol in controllers(args)]
    return out


def t_interval(x: np.ndarray) -> tuple[float, float, float]:
    """Mean and 95 % t interval."""
    from scipy import stats

    x = np.asarray(x, float)
    mean = float(np.mean(x))
    if x.size < 2:
        return mean, math.nan, math.nan
    half = float(stats.t.ppf(0.975, x.size - 1) * np.std(x, ddof=1) / math.sqrt(x.size))
    return mean, mean - half, mean + half


def ratio_interval(dec: np.ndarray, cen: np.ndarray, n_boot: int = 10000,
                   seed: int = 0) -> tuple[float, float, float]:
    """Geometric mean of ``dec / cen`` over paired scenarios, 95 % bootstrap interval."""
    lr = np.log(np.asarray(dec, float) / np.asarray(cen, float))
    rng = np.random.default_rng(seed)
    boot = lr[rng.integers(0, lr.size, (n_boot, lr.size))].mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(np.exp(lr.mean())), float(np.exp(lo)), float(np.exp(hi))


def _fmt(v: float, key: str) -> str:
    return f"{v:.0f}" if key == "heat_cost" else f"{v:.2f}" if key == "T_f" else f"{v:.3f}"


def _count(rows: list[dict[str, Any]]) -> str:
    """How many random scenarios per M have a run of every controller."""
    have: dict[str, set[str]] = {}
    for r in rows:
        if r["group"] == "random":
            have.setdefault(r["scenario"], set()).add(r["policy"])
    full = [s for s, p in have.items() if set(CONTROLLERS) <= p]
    per = {m: sum(s.startswith(f"team_M{m}_") for s in full) for m in (5, 7, 9)}
    return ", ".join(f"M = {m}: {n}" for m, n in per.items()) + " scenarios"


def report(rows: list[dict[str, Any]], args: argparse.Namespace, cpu: float,
           cmd: str) -> tuple[str, dict[str, Any], str]:
    """The page, the summary numbers and the headline section of docs/decentralised.md."""
    ok = [r for r in rows if "error" not in r]
    pols = controllers(args)
    lines = ["# The price of decentralisation", "",
             "The paper's NMPC is decentralised: each agent optimises its own curve against the",
             "curves the others shared one period earlier. `agents.central` solves one problem",
             "for the whole team instead: every agent's free control points are its decision",
             "variables, the heats are predicted from the joint curves, the cost is the sum of",
             "the agents' costs (7) (so the heat term weighs N times) and every agent keeps its",
             "own constraints (10)-(11), (8)-(9), (18)-(20); it is built once per team and each",
             "call only updates parameters. It is solved with `sqpmethod` (qpOASES, exact",
             "Hessian, to convergence); the decentralised NMPC runs its default real-time",
             "iteration. Heat cost: ∫ξᵀHξ dt over the episode (the sum of the periods'",
             "integrals), as [decentralised.md](decentralised.md); T_f, T_n, T_o, V as",
             "Sec. VII.", "",
             ("Produced by one command (CPU time of all runs: "
             f"{cpu / 60:.1f} min):"), "", f"    {cmd}", "",
             (f"Durations: V-C {args.vc_duration:g} s, horizon study {args.horizon_duration:g} s,"
              f" random scenarios {args.random_duration:g} s ({_count(ok)}; shorter than the"
              " paper's 150 s and fewer than 30 per M to keep the CPU time of a shared machine"
              " in check)."), ""]
    # V-C
    lines += ["## Sec. V-C", "", ("| scenario | controller | heat cost | T_f [s] | T_n | T_o |"
              " V [m/s] | solve CPU median [ms] |"), "|---|---|---|---|---|---|---|---|"]
    for r in ok:
        if r["group"] == "V-C":
            med = r["solve_cpu_median"]
            lines.append(f"| {r['scenario']} | {name(r['policy'])} | {r['heat_cost']:.0f} |"
                         f" {r['T_f']:.2f} | {r['T_n']:.3f} | {r['T_o']:.3f} | {r['V']:.3f} |"
                         f" {'—' if med is None else f'{1e3 * med:.1f}'} |")
    lines += ["", "The decentralised NMPC's solve time is one agent's (three solves per period);",
              "the centralised one's is the team's single solve.", ""]
    # random
    rand = [r for r in ok if r["group"] == "random"]
    by = {(r["scenario"], r["policy"]): r for r in rand}
    scen = sorted(s for s in {r["scenario"] for r in rand}  # paired: every controller ran
                  if all((s, pol) in by for pol in CONTROLLERS))
    lines += ["## Random three-UAV scenarios", "",
              "Mean over the scenarios with its 95 % t interval.", "",
              "| M | controller | heat cost | T_f [s] | T_n | T_o | V [m/s] |",
              "|---|---|---|---|---|---|---|"]
    summary: dict[str, Any] = {}
    for level in ("5", "7", "9", "all"):
        names = [s for s in scen if level == "all" or s.startswith(f"team_M{level}_")]
        for pol in pols:
            vals = {k: [by[(s, pol)][k] for s in names if (s, pol) in by] for k in METRICS}
            if not vals["T_f"]:
                continue
            cells = []
            for k in METRICS:
                mean, lo, hi = t_interval(np.array(vals[k]))
                summary[f"{level}|{pol}|{k}"] = [mean, lo, hi]
                cells.append(_fmt(mean, k) if math.isnan(lo) else
                             f"{_fmt(mean, k)} [{_fmt(lo, k)}, {_fmt(hi, k)}]")
            lines.append(f"| {level} | {name(pol)} | " + " | ".join(cells) + " |")
    price = ["### The price of decentralisation", "",
              "Decentralised over centralised on the same scenario: geometric mean of the",
              "ratio with its 95 % bootstrap interval (10 000 resamples of the scenarios). A",
              "heat-cost ratio above 1 is what decentralisation costs; T_n above 1 and T_f, T_o",
              "below 1 would favour the decentralised controller.", "",
              "| M | scenarios | heat cost | T_f | T_n | T_o | V |", "|---|---|---|---|---|---|---|"]
    lines.append("")
    for level in ("5", "7", "9", "all"):
        names = [s for s in scen if (level == "all" or s.startswith(f"team_M{level}_"))
                 and (s, "nmpc") in by and (s, "central") in by]
        if not names:
            continue
        cells = []
        for k in METRICS:
            dec = np.array([by[(s, "nmpc")][k] for s in names])
            cen = np.array([by[(s, "central")][k] for s in names])
            if np.any(dec <= 0) or np.any(cen <= 0):
                cells.append("—")
                continue
            g, lo, hi = ratio_interval(dec, cen)
            summary[f"price|{level}|{k}"] = [g, lo, hi]
            cells.append(f"{g:.3f} [{lo:.3f}, {hi:.3f}]")
        price.append(f"| {level} | {len(names)} | " + " | ".join(cells) + " |")
    lines += price
    # the learned team
    learned = [""]
    if args.learned:
        cmp = central_learned.comparison(rows, pols[-1], ratio_interval)
        summary["learned"] = cmp
        learned = central_learned.learned_lines(cmp, pols[-1])
        learned += [central_learned.verdict(cmp, pols[-1]), ""]
        lines += ["", "## The learned team", "", ("Heat cost (V-C: one run; random: the mean"
                  " over the scenarios every controller ran)."), ""] + learned[:-1]
    else:
        lines += ["", "## The learned team", "", "No learned policy given (`--learned PATH`).",
                  ""]
    # horizon
    lines += ["", "## Horizon study", "",
              "Both NMPCs with T_f = " + ", ".join(f"{h:g}" for h in args.horizons)
              + " s (prediction step 0.05 s, so N_f = 20 T_f).", "",
              ("| scenario | T_f horizon [s] | controller | heat cost | T_f [s] | T_n | T_o |"
              " V [m/s] | solve CPU median [ms] | failures |"),
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted((r for r in ok if r["group"] == "horizon"),
                    key=lambda r: (r["scenario"], r["horizon"], r["policy"])):
        lines.append(f"| {r['scenario']} | {r['horizon']:g} | {name(r['policy'])} |"
                     f" {r['heat_cost']:.0f} | {r['T_f']:.2f} | {r['T_n']:.3f} |"
                     f" {r['T_o']:.3f} | {r['V']:.3f} | {1e3 * r['solve_cpu_median']:.1f} |"
                     f" {r['failures']} |")
    lines.append("")
    for r in rows:
        if "error" in r:
            lines.append(f"- not run: {r['scenario']} {r['policy']}: {r['error'][:120]}")
    head = ["## The price of decentralisation", "",
            ("Decentralised NMPC (the paper's), centralised NMPC (`agents.central`: one problem"
            " for the whole team), PTF and the learned team (one shared policy, each UAV on"
            " its own observation), paired on the same scenarios: the V-C scenarios"
            f" ({args.vc_duration:g} s) and random three-UAV scenarios on the campaign map"
            f" ({args.random_duration:g} s; {_count(ok)}). Heat cost: ∫ξᵀHξ dt over the"
            " episode. Settings, the other metrics and the horizon study:"
            " [central.md](central.md). Written by one command:"), "", f"    {cmd}", "",
            "### Heat cost", ""]
    head += learned if args.learned else ["No learned policy given (`--learned PATH`).", ""]
    head += ["### Decentralised over centralised NMPC"] + price[1:] + [""]
    return "\n".join(lines) + "\n", summary, "\n".join(head) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/central.md", help="the markdown report")
    ap.add_argument("--vc-duration", type=float, default=60.0)
    ap.add_argument("--horizon-duration", type=float, default=30.0)
    ap.add_argument("--random-duration", type=float, default=30.0)
    ap.add_argument("--replicates", type=int, default=10, help="random scenarios per M")
    ap.add_argument("--horizons", type=float, nargs="+", default=[1.5, 3.0, 6.0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--groups", nargs="+", default=None,
                    help="run only these groups (V-C, horizon, random)")
    ap.add_argument("--learned", default=None, metavar="PATH",
                    help="a learned model folder: its runs on the V-C and random scenarios")
    ap.add_argument("--decentralised-doc", default=None, metavar="FILE",
                    help="the page that gets the headline section (default:"
                         " decentralised.md beside --out)")
    ap.add_argument("--resume", action="store_true", help="keep the runs made already")
    ap.add_argument("--report-only", action="store_true", help="no run: the page from the runs")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    jsonl = out.with_suffix(".runs.jsonl")
    todo = tasks(args)
    keys = {_key(t[0], t[1], t[3], t[4], t[5]) for t in todo}
    rows: list[dict[str, Any]] = []
    if (args.resume or args.report_only) and jsonl.exists():
        for line in jsonl.read_text().splitlines():
            r = json.loads(line)
            if _key(r["group"], r["scenario"], r["policy"], r.get("duration", 1.0),
                    r["horizon"]) in keys:
                rows.append(r)
    have = {_key(r["group"], r["scenario"], r["policy"], r.get("duration", 1.0), r["horizon"])
            for r in rows}
    todo = [] if args.report_only else [
        t for t in todo if _key(t[0], t[1], t[3], t[4], t[5]) not in have
        and (args.groups is None or t[0] in args.groups)]
    c0 = time.process_time()
    with ProcessPoolExecutor(max_workers=args.workers) as pool, open(jsonl, "a") as log:
        for fut in as_completed([pool.submit(run, t) for t in todo]):
            row = fut.result()  # written as they finish: a stopped study keeps them
            rows.append(row)
            log.write(json.dumps(row) + "\n")
            log.flush()
    order = {k: i for i, k in enumerate(_key(t[0], t[1], t[3], t[4], t[5])
                                          for t in tasks(args))}
    rows.sort(key=lambda r: order.get(_key(r["group"], r["scenario"], r["policy"],
                                           r.get("duration", 1.0), r["horizon"]), 1 << 30))
    cpu = sum(r.get("cpu_time", 0.0) for r in rows) + time.process_time() - c0
    cmd = (f"python scripts/central_study.py --out {args.out} --vc-duration {args.vc_duration:g}"
           f" --horizon-duration {args.horizon_duration:g} --random-duration"
           f" {args.random_duration:g} --replicates {args.replicates} --horizons "
           + " ".join(f"{h:g}" for h in args.horizons) + f" --workers {args.workers}"
           + (f" --learned {args.learned}" if args.learned else ""))
    text, summary, head = report(rows, args, cpu, cmd)
    out.write_text(text)
    doc = Path(args.decentralised_doc or out.with_name("decentralised.md"))
    central_learned.write_section(doc, head, BEGIN, END)
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                check=False).stdout.strip()
    except OSError:
        commit = ""
    out.with_suffix(".json").write_text(json.dumps(
        {"command": cmd, "commit": commit, "cpu_time": cpu, "summary": summary, "runs": rows},
        indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
