"""The deadlock escape, on by default, against the runs without it: the table of
docs/extensions.md ("Never worse").

Each run is made with the same seed as ``mode: detect`` (stalls counted, nothing
changed: the controller as without the monitor) and with the default (``mode: escape``).
Until the first persistent detection (a stall lasting ``persist`` windows, the one that
starts an escape) the two are the same computation (the escape's POI weights stay 1), so a
pair without one is identical by construction; on the packaged scenarios
both runs are made anyway and compared bit for bit. Runs:

* every packaged scenario with the NMPC and the PTF (seed 0, the scenario's duration);
* ``--random`` campaign-style scenarios with a no-fly zone: the Sec. VII map (6 m x 6 m,
  M POIs uniform in [1, 5]^2, xi_0 uniform in [0, 10], start (3, 3)), M cycling through
  5, 7, 9, plus one zone of radius 1 m centred on a POI drawn at random among those at
  least 1.5 m from the start (the paper's "no-fly zone that occludes a point of interest").
  Replicate r of level M draws from ``SeedSequence([BASE_SEED, M, r])``. The NMPC only
  (``--random-ptf`` adds the PTF); the default run is made only where the detect run has
  a persistent detection (the escape fires).

A pair is *identical* when the two trajectories are bit-identical (positions, heats); the
table gives, per pair, the detections and the change of the cost integral of xi^T H xi.

Usage::

    python scripts/deadlock_never_worse.py --out runs/deadlock_never_worse   # ~10 min CPU
    python scripts/deadlock_never_worse.py --random 6 --duration 60 --out runs/dnw_quick
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

BASE_SEED = 2412
ZONE_RADIUS = 1.0
#: packaged files that are not scenarios
NOT_SCENARIOS = ("campaign", "campaign_learned", "campaign_sensitivity_kv2",
                 "campaign_sensitivity_ptf_v06", "ptf_tuned")


def random_zone_scenario(m: int, r: int) -> dict[str, Any]:
    """Replicate ``r`` of the campaign map with ``m`` POIs and a zone over one of them."""
    from heatmon_env.scenario import load_scenario

    base = load_scenario("campaign_scenario").model_dump(mode="json", exclude_none=True)
    rng = np.random.default_rng(np.random.SeedSequence([BASE_SEED, m, r]))
    xy = rng.uniform(1.0, 5.0, (m, 2))
    xi0 = rng.uniform(0.0, 10.0, m)
    start = np.asarray(base["robots"][0]["start"][:2])
    far = np.flatnonzero(np.linalg.norm(xy - start, axis=1) >= ZONE_RADIUS + 0.5)
    k = int(rng.choice(far))
    base["name"] = f"campaign_zone_M{m}_r{r}"
    base["pois"] = {"positions": xy.round(6).tolist(), "xi0": xi0.round(6).tolist()}
    base["no_fly_zones"] = [{"center": xy[k].round(6).tolist(), "radius": ZONE_RADIUS,
                             "covers_pois": True}]
    return base


def run(task: tuple[str, Any, str, float | None, bool]) -> dict[str, Any]:
    """Both runs of one (scenario, policy) pair and their comparison (the default run
    skipped when ``lazy`` and no stall persisted: the escape never fires, the same run)."""
    from heatmon import simulate
    from heatmon.stalls import visit_counts
    from heatmon.trajectory import trajectory_metrics

    name, scenario, policy, duration, lazy = task
    out: dict[str, Any] = {"scenario": name, "policy": policy}
    trajs = {}
    c0 = time.process_time()
    for mode in ("detect", "default"):
        kw = {"deadlock": {"mode": "detect"}} if mode == "detect" else {}
        try:
            tr = simulate(scenario, policy, duration=duration, seed=0, policy_kwargs=kw)
        except Exception as err:  # noqa: BLE001  (a scenario the policy does not drive)
            return {**out, "error": f"{type(err).__name__}: {err}"[:200]}
        m = trajectory_metrics(tr)
        dl = [tr.policy_stats[a].extra.get("deadlock") or {} for a in tr.agents]
        out[mode] = {"T_f": m.T_f, "T_n": m.T_n, "T_o": m.T_o, "V": m.V,
                     "cost": float(np.sum(tr.cost)), "visits": visit_counts(tr),
                     "detections": int(sum(d.get("detections", 0) for d in dl)),
                     "persistent": int(sum(d.get("persistent", 0) for d in dl)),
                     "escapes": int(sum(d.get("escapes", 0) for d in dl)),
                     "no_fly_violations": int(np.sum(tr.violations.get("no_fly", 0)))}
        trajs[mode] = tr
        if lazy and mode == "detect" and out["detect"]["persistent"] == 0:
            out["default"] = dict(out["detect"])
            out["identical"], out["cost_change"] = True, 0.0
            out["compared"] = "by construction"
            out["cpu_time"] = time.process_time() - c0
            return out
    a, b = trajs["detect"], trajs["default"]
    out["compared"] = "bit for bit"
    out["identical"] = bool(np.array_equal(a.p, b.p) and np.array_equal(a.xi, b.xi))
    out["cost_change"] = out["default"]["cost"] / out["detect"]["cost"] - 1.0
    out["cpu_time"] = time.process_time() - c0
    return out


def tasks(n_random: int, duration: float | None, random_ptf: bool = False,
          configs: list[str] | None = None, lazy: bool = False,
          policies: tuple[str, ...] = ("nmpc", "ptf"),
          ) -> list[tuple[str, Any, str, float | None, bool]]:
    """The packaged scenarios (``configs``, default all; ``policies``), then ``n_random``
    random zone scenarios (the default run only where the escape fires)."""
    from heatmon_env.scenario import list_configs

    names = [c for c in list_configs() if c not in NOT_SCENARIOS] if configs is None else configs
    out = [(c, c, pol, duration, lazy) for c in names for pol in policies]
    for i in range(n_random):
        m, r = (5, 7, 9)[i % 3], i // 3
        sc = random_zone_scenario(m, r)
        out += [(sc["name"], sc, pol, duration, True)
                for pol in (("nmpc", "ptf") if random_ptf else ("nmpc",))]
    return out


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of the pairs."""
    head = ("| scenario | policy | detections / persistent (detect) | escapes (default) |"
            " identical | cost detect | cost default | change | T_f detect / default [s] |"
            " V detect / default [m/s] |\n|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['scenario']} | {r['policy']} | — | — | — | — | — | — |"
                         f" not run: {r['error'][:60]} | — |")
            continue
        a, b = r["detect"], r["default"]
        lines.append(f"| {r['scenario']} | {r['policy']} | {a['detections']} /"
                     f" {a.get('persistent', '—')} |"
                     f" {b['escapes']} | {'yes' if r['identical'] else 'no'} |"
                     f" {a['cost']:.0f} | {b['cost']:.0f} | {100 * r['cost_change']:+.1f} % |"
                     f" {a['T_f']:.1f} / {b['T_f']:.1f} | {a['V']:.3f} / {b['V']:.3f} |")
    return head + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/deadlock_never_worse", help="output folder")
    ap.add_argument("--random", type=int, default=30, help="random zone scenarios")
    ap.add_argument("--duration", type=float, default=None, help="episode length [s]")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--only-random", action="store_true", help="skip the packaged scenarios")
    ap.add_argument("--random-ptf", action="store_true", help="the PTF on the random ones too")
    ap.add_argument("--configs", nargs="+", default=None, help="packaged scenarios (all)")
    ap.add_argument("--policies", nargs="+", default=["nmpc", "ptf"])
    ap.add_argument("--lazy", action="store_true",
                    help="packaged scenarios too: the default run only where detect fires")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = tasks(args.random, args.duration, args.random_ptf, args.configs, args.lazy,
                 tuple(args.policies))
    if args.only_random:
        todo = [t for t in todo if t[0].startswith("campaign_zone")]
    c0 = time.process_time()
    rows = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool, \
            open(out / "rows.jsonl", "w") as log:
        for row in pool.map(run, todo):  # written as they come: a stopped study keeps them
            rows.append(row)
            log.write(json.dumps(row) + "\n")
            log.flush()
    cpu = sum(r.get("cpu_time", 0.0) for r in rows) + time.process_time() - c0
    ok = [r for r in rows if "error" not in r]
    fired = [r for r in ok if not r["identical"]]
    summary = {
        "pairs": len(ok), "identical": len(ok) - len(fired),
        "identical_without_detection": sum(r["identical"] for r in ok
                                           if r["detect"]["detections"] == 0),
        "without_detection": sum(r["detect"]["detections"] == 0 for r in ok),
        "with_persistent": sum(r["detect"]["persistent"] > 0 for r in ok),
        "identical_without_persistent": sum(r["identical"] for r in ok
                                            if r["detect"]["persistent"] == 0),
        "changed": len(fired), "changed_lower_cost": sum(r["cost_change"] < 0 for r in fired),
        "changed_higher_cost": sum(r["cost_change"] > 0 for r in fired),
        "cost_changes_pct": sorted(round(100 * r["cost_change"], 2) for r in fired),
        "cpu_time": cpu,
    }
    cmd = "python scripts/deadlock_never_worse.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    (out / "results.json").write_text(json.dumps(
        {"command": cmd, "summary": summary, "rows": rows}, indent=1))
    (out / "table.md").write_text(table(rows))
    print(table(rows))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
