"""Ground station or consensus, over a network that drops messages: the NMPC on three_uav_kd1.

Usage::

    .venv/bin/python scripts/decentralised_study.py [--duration 60] [--seeds 0 1 2] [--jobs 1]

Runs :func:`heatmon.simulate` with the NMPC on the V-C scenario ``three_uav_kd1`` for every
cell of (heat map: ``ground_station`` / ``consensus``) x (drop probability: 0, 0.2, 0.5),
complete graph, no delay, a message every period. The scenario has fixed POIs and starts
and the NMPC is deterministic, so the seed only draws the drops: a cell without drops is
run once (its seeds would repeat it bit for bit). A supplement runs the consensus on a
chain graph uav_0 - uav_1 - uav_2 with and without the consensus term. Writes
``docs/decentralised.md`` (the table, the figures, the settings) with the figures in
``docs/figures/decentralised/`` and the numbers in ``results.json`` beside them.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = "three_uav_kd1"
AGENTS = ["uav_0", "uav_1", "uav_2"]
DROPS = (0.0, 0.2, 0.5)
MAPS = ("ground_station", "consensus")
METRICS = ("T_f", "T_n", "T_o", "V", "heat_cost", "err_mean", "err_max", "curve_age")
LABELS = {"T_f": "T_f [s]", "T_n": "T_n", "T_o": "T_o", "V": "V [m/s]",
          "heat_cost": "∫ξᵀHξ dt", "err_mean": "mean |ξ̂ − ξ|", "err_max": "max |ξ̂ − ξ|",
          "curve_age": "others' curve age [s]"}
CHAIN = {"graph": "fixed", "edges": [["uav_0", "uav_1"], ["uav_1", "uav_2"]]}


def run_cell(task: dict[str, Any]) -> dict[str, Any]:
    """One episode; its metrics and, when asked, the estimate and true heat series."""
    from agents.base import TeamPolicy, make_policy
    from heatmon import simulate

    class Recorder(TeamPolicy):
        """The NMPC team, recording what each agent acts on at every decision."""

        def __init__(self) -> None:
            team = make_policy("nmpc", AGENTS)
            self.policies, self.action_mode = team.policies, team.action_mode
            self.xi_hat: list[np.ndarray] = []
            self.xi_true: list[np.ndarray] = []
            self.ages: list[float] = []
            self.oldest: list[list[float]] = []  # per agent, its oldest curve of another

        def act(self, observations: dict, infos: dict) -> dict:
            hat = np.stack([infos[a]["xi"] for a in AGENTS])
            self.xi_hat.append(hat)
            self.xi_true.append(hat[0] - infos[AGENTS[0]]["xi_error"])
            self.ages.append(float(np.mean([o["age"] for a in AGENTS
                                            for o in infos[a]["others"].values()])))
            self.oldest.append([max(o["age"] for o in infos[a]["others"].values())
                                for a in AGENTS])
            return super().act(observations, infos)

    over = {f"communication.{k}": v for k, v in task["comms"].items()}
    team = Recorder()
    traj = simulate(SCENARIO, team, duration=task["duration"], seed=task["seed"], **over)
    m = traj.metrics()
    err = np.abs(np.array(team.xi_hat) - np.array(team.xi_true)[:, None, :])
    out = {**{k: task[k] for k in ("cell", "seed")}, "T_f": m.T_f, "T_n": m.T_n, "T_o": m.T_o,
           "V": m.V, "heat_cost": float(np.sum(traj.cost)), "err_mean": float(err.mean()),
           "err_max": float(err.max()), "err_agent": err.mean(axis=(0, 2)).tolist(),
           "curve_age": float(np.mean(team.ages[1:])), "wall_time": traj.wall_time}
    k, j, _ = np.unravel_index(int(np.argmax(err)), err.shape)  # the largest error
    out["worst"] = {"t": float(traj.t[k]), "agent": AGENTS[j],
                    "oldest_curve": float(np.array(team.oldest)[k, j]),
                    "oldest_curve_mean": float(np.mean(np.array(team.oldest)[1:]))}
    if task.get("series"):
        out["series"] = {"t": traj.t[:-1].tolist(), "xi_hat": np.array(team.xi_hat).tolist(),
                         "xi_true": np.array(team.xi_true).tolist()}
    return out


def tasks(duration: float, seeds: list[int]) -> list[dict[str, Any]]:
    out = []
    for hm in MAPS:
        for p in DROPS:
            for s in (seeds if p > 0 else seeds[:1]):
                out.append({"cell": f"{hm}|{p}", "seed": s, "duration": duration,
                            "comms": {"heat_map": hm, "drop_probability": p},
                            "series": hm == "consensus" and p in (0.0, 0.5)})
    for gain in (0.0, 2.0):
        out.append({"cell": f"chain|{gain}", "seed": seeds[0], "duration": duration,
                    "comms": {"heat_map": "consensus", "consensus_gain": gain, **CHAIN},
                    "series": gain == 2.0})
    # drop 0.5 on the complete graph: without the consensus term (local integration only),
    # and with the others unknown until their first message arrives (no deployment prior)
    for s in seeds:
        out.append({"cell": "local|0.5", "seed": s, "duration": duration,
                    "comms": {"heat_map": "consensus", "consensus_gain": 0.0,
                              "drop_probability": 0.5}})
        out.append({"cell": "cold|0.5", "seed": s, "duration": duration,
                    "comms": {"heat_map": "consensus", "deployment_known": False,
                              "drop_probability": 0.5}})
    return out


# ---------------------------------------------------------------------- figures
def _plot_estimates(runs: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown: dict[str, dict] = {}  # per cell, the run whose estimate strays most
    for r in runs:
        if "series" in r and (r["cell"] not in shown or r["err_max"] > shown[r["cell"]]["err_max"]):
            shown[r["cell"]] = r
    fig, axes = plt.subplots(len(shown), 2, figsize=(10, 2.4 * len(shown)), sharex=True,
                             dpi=110, gridspec_kw={"width_ratios": [3, 2]}, squeeze=False)
    for (ax, ax_e), r in zip(axes, shown.values()):
        s = r["series"]
        t, hat, true = np.array(s["t"]), np.array(s["xi_hat"]), np.array(s["xi_true"])
        i = int(np.argmax(np.abs(hat - true[:, None, :]).max(axis=(0, 1))))  # worst POI
        ax.plot(t, true[:, i], "k", lw=2.2, label="true ξ (world)")
        for j, a in enumerate(AGENTS):
            style = {"lw": 1.0, "ls": ("-", "--", ":")[j]}
            ax.plot(t, hat[:, j, i], label=f"ξ̂ of {a}", **style)
            ax_e.plot(t, hat[:, j, i] - true[:, i], **style)
        ax.set_ylabel(f"ξ of POI {i}")
        ax.set_title(f"{_cell_title(r['cell'])}, seed {r['seed']}", fontsize=9)
        ax_e.set_title("ξ̂ − ξ of that POI", fontsize=9)
        ax_e.axhline(0.0, color="k", lw=0.6)
    axes[0, 0].legend(fontsize=7, ncol=2, loc="lower left")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    path = out / "estimate_vs_truth.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def _cell_title(cell: str) -> str:
    kind, val = cell.split("|")
    if kind == "chain":
        return f"consensus, chain graph uav_0 - uav_1 - uav_2, kappa = {val} 1/s"
    return f"{kind.replace('_', ' ')}, drop probability {val}, complete graph"


def _plot_metrics(summary: dict, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ("T_f", "T_n", "T_o", "V", "heat_cost", "err_mean")
    fig, axes = plt.subplots(2, 3, figsize=(9.5, 5.2), dpi=110)
    for ax, k in zip(axes.ravel(), keys):
        for hm, mk in zip(MAPS, ("o-", "s--")):
            cells = [summary[f"{hm}|{p}"][k] for p in DROPS]
            mean = np.array([c["mean"] for c in cells])
            lo = mean - np.array([c["min"] for c in cells])
            hi = np.array([c["max"] for c in cells]) - mean
            ax.errorbar(DROPS, mean, yerr=[lo, hi], fmt=mk, capsize=3,
                        label=hm.replace("_", " "))
        ax.set_title(LABELS[k], fontsize=9)
        ax.set_xticks(DROPS)
    for ax in axes[-1]:
        ax.set_xlabel("drop probability")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    path = out / "metrics_vs_drop.png"
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- report
def summarise(runs: list[dict]) -> dict[str, dict[str, dict[str, float]]]:
    """Per cell and metric: mean, std, min, max over its runs, and the run count."""
    cells: dict[str, list[dict]] = {}
    for r in runs:
        cells.setdefault(r["cell"], []).append(r)
    out = {}
    for cell, rs in cells.items():
        out[cell] = {k: {"mean": float(np.mean([r[k] for r in rs])),
                         "std": float(np.std([r[k] for r in rs])),
                         "min": float(np.min([r[k] for r in rs])),
                         "max": float(np.max([r[k] for r in rs]))} for k in METRICS}
        out[cell]["n"] = len(rs)
        out[cell]["err_agent"] = np.mean([r["err_agent"] for r in rs], axis=0).tolist()
    return out


def _fmt(c: dict[str, float], digits: int) -> str:
    s = f"{c['mean']:.{digits}f}"
    return s + (f" ± {c['std']:.{digits}f}" if c["std"] > 0 else "")


def _rows(summary: dict, cells: list[tuple[str, str]]) -> list[str]:
    digits = {"T_f": 2, "T_n": 3, "T_o": 3, "V": 3, "heat_cost": 1, "err_mean": 4,
              "err_max": 3, "curve_age": 3}
    rows = ["| setting | runs | " + " | ".join(LABELS[k].replace("|", "\\|") for k in METRICS)
            + " |",
            "|---|---|" + "---|" * len(METRICS)]
    for cell, label in cells:
        c = summary[cell]
        rows.append(f"| {label} | {c['n']} | " + " | ".join(
            _fmt(c[k], digits[k]) for k in METRICS) + " |")
    return rows


def _pct(a: float, b: float) -> str:
    return f"{100 * (b - a) / abs(a):+.1f} %"


def _versus(summary: dict, a: str, b: str, keys: tuple[str, ...]) -> tuple[list[str], list[str]]:
    """The metrics whose means differ between settings a and b by more than twice the larger
    of their seed-to-seed standard deviations, and the others (phrases "T_f +3.0 %")."""
    beyond, within = [], []
    for k in keys:
        ca, cb = summary[a][k], summary[b][k]
        name = {"heat_cost": "heat cost", "err_mean": "mean error", "err_max": "max error"}
        phrase = f"{name.get(k, k)} {_pct(ca['mean'], cb['mean'])}"
        spread = max(ca["std"], cb["std"])
        (beyond if abs(cb["mean"] - ca["mean"]) > 2 * spread else within).append(phrase)
    return beyond, within


def _judge(beyond: list[str], within: list[str]) -> str:
    if not beyond:
        return ("every difference is within twice the seed-to-seed standard deviation ("
                + ", ".join(within) + ")")
    return ("beyond twice the seed-to-seed standard deviation: " + ", ".join(beyond)
            + ("; within it: " + ", ".join(within) if within else ""))


def _change(a: float, b: float, digits: int = 2) -> str:
    word = "falls" if b < a else "rises" if b > a else "stays"
    return f"{word} from {a:.{digits}f} to {b:.{digits}f}"


COVERAGE = ("T_f", "T_n", "T_o", "V", "heat_cost")


def write_markdown(summary: dict, runs: list[dict], args: argparse.Namespace, wall: float,
                   figs: list[Path]) -> str:
    main_rows = _rows(summary, [(f"{hm}|{p}", f"{hm.replace('_', ' ')}, drop {p}")
                                for hm in MAPS for p in DROPS])
    side_rows = _rows(summary, [("consensus|0.5", "consensus, κ = 2 1/s (as above)"),
                                ("local|0.5", "local integration only, κ = 0"),
                                ("cold|0.5", "consensus, others unknown until heard")])
    c0, c5 = summary["consensus|0.0"], summary["consensus|0.5"]
    ch0, ch2 = summary["chain|0.0"], summary["chain|2.0"]
    rel = Path("figures") / "decentralised"
    same0 = all(abs(c0[k]["mean"] - summary["ground_station|0.0"][k]["mean"])
                <= 1e-3 * abs(summary["ground_station|0.0"][k]["mean"]) for k in COVERAGE[:4])
    vs = {p: _judge(*_versus(summary, f"ground_station|{p}", f"consensus|{p}", COVERAGE))
          for p in DROPS[1:]}
    drop_gcs = _judge(*_versus(summary, "ground_station|0.0", "ground_station|0.5", COVERAGE))
    worst = max((r for r in runs if r["cell"] == "consensus|0.5"), key=lambda r: r["err_max"])
    w = worst["worst"]
    gcs_cost = [summary[f"ground_station|{p}"]["heat_cost"] for p in DROPS[1:]]
    spread = max(c["max"] / c["min"] - 1 for c in gcs_cost)
    local_b, local_w = _versus(summary, "local|0.5", "consensus|0.5", ("err_mean", "err_max"))
    local_vs = _judge(local_b, local_w) + (
        ". Over a complete graph every agent hears every robot again within a few periods, so its"
        " local integration is nearly complete and the consensus has little to correct"
        if not local_b else "")
    cold_vs = _judge(*_versus(summary, "consensus|0.5", "cold|0.5",
                              ("err_mean", "err_max") + COVERAGE))
    chain_rows = [("| consensus gain κ | mean \\|ξ̂ − ξ\\| of uav_0, uav_1, uav_2 | ∫ξᵀHξ dt |"
                   " T_f [s] | T_o |"), "|---|---|---|---|---|"]
    for gain, c in (("0 (local integration only)", ch0), ("2 1/s", ch2)):
        chain_rows.append(f"| {gain} | " + ", ".join(f"{e:.3f}" for e in c["err_agent"])
                          + f" | {c['heat_cost']['mean']:.1f} | {c['T_f']['mean']:.2f} |"
                          f" {c['T_o']['mean']:.3f} |")
    e0, e2 = ch0["err_agent"], ch2["err_agent"]
    seeds = " ".join(map(str, args.seeds))
    return f"""# Without a ground station, over a lossy network

The paper's agents read the heat map from a ground control station (GCS) and receive every
other agent's curve one control period after it was issued. Its conclusion proposes to remove
the central unit with a dynamic consensus on the heat values. Here each agent keeps its own
estimate ξ̂ (`communication.heat_map: consensus`; the update is written out in
[model.md](model.md#without-a-ground-station)) and the messages travel over a modelled
network whose drops are seeded by `reset(seed)`. The reward and these metrics use the true
heats of the world; each NMPC acts on its agent's estimate.

Produced by one command ({wall / 60:.1f} min of wall time with {args.jobs} process(es)):

    .venv/bin/python scripts/decentralised_study.py --duration {args.duration:g} --seeds {seeds} --jobs {args.jobs}

Settings: `{SCENARIO}` (Sec. V-C: three UAVs, five POIs, K_d = 1) with the NMPC at its
default settings, episodes of {args.duration:g} s, complete graph, no delay, a message every
period, consensus gain κ = 2 1/s, the others' starts known at deployment. A setting with drops
is run for the seeds {', '.join(map(str, args.seeds))}; the scenario's POIs and starts are fixed
and the NMPC is deterministic, so without drops every seed gives the same run bit for bit and
that setting is run once. A drop loses one message on one link (the curve, the position and,
under consensus, the heat estimate it carries); a seed loses the same messages in both
heat-map settings, and every message lost at 0.2 is also lost at 0.5. With a GCS the drops
only age the others' curves; the heats are the station's. Code: `{_commit()}` (the numbers
follow the NMPC and the safety layer of that state; `results.json` beside the figures holds
every run).

## Results

Mean ± standard deviation over the runs of a setting (no ± when the runs agree or there is
one). T_f: mean longest uncovered interval; T_n: mean covered fraction; T_o: coverage
inhomogeneity (Sec. VII, coverage radius 0.5 m); V: mean planar speed; ∫ξᵀHξ dt: the heat
cost of (7) over the episode, from the true heats; |ξ̂ − ξ|: estimate error over agents,
POIs and decisions (mean; max: the largest of a run, averaged over runs); curve age: mean age
of the others' curves an agent holds (0.05 s is the paper's one period).

{chr(10).join(main_rows)}

![metrics against the drop probability]({rel / figs[1].name})

*Each metric against the drop probability (markers: mean; bars: min to max over the seeds).*

- Without drops every agent receives every curve and integrates the same equations as the
  station from them: the estimate stays within {c0['err_max']['mean']:.2g} of the true map
  (mean error {c0['err_mean']['mean']:.1g}), and the run's T_f, T_n, T_o and V
  {"agree with the GCS run to 0.1 %" if same0 else "differ from the GCS run"} (heat cost
  {_pct(summary['ground_station|0.0']['heat_cost']['mean'], c0['heat_cost']['mean'])}).
- Consensus against GCS with drops: at 0.2, {vs[0.2]}; at 0.5, {vs[0.5]}.
- {"The closed loop is sensitive to small perturbations: t" if spread > 0.05 else "T"}he GCS
  runs of one drop probability, which differ only in which curves arrive late, differ by up
  to {100 * spread:.0f} % in heat cost (largest over smallest, minus one); from drop 0 to 0.5
  under the GCS, {drop_gcs}. With three seeds a setting's mean resolves differences larger
  than its seed-to-seed spread only.
- At drop 0.5 the others' curves are on average {c5['curve_age']['mean']:.3f} s old instead of
  0.05 s; the mean estimate error is {c5['err_mean']['mean']:.2g}, with excursions (max
  {worst['err_max']:.2f} in the worst run, seed {worst['seed']}, at t = {w['t']:.1f} s, by
  {w['agent']}). At that moment {w['agent']}'s oldest curve of another robot was
  {w['oldest_curve']:.2f} s old (mean of that quantity over the run: {w['oldest_curve_mean']:.2f}
  s): a run of lost messages makes an agent extrapolate an old curve of a robot that has since
  replanned, and near a POI the steep decrement (6) is then integrated at the wrong place.

![estimate against truth]({rel / figs[0].name})

*Left: the POI whose estimate strays most, its true heat (black) and each agent's estimate;
right: the estimate errors of that POI. At drop 0.5 the run of the largest error is shown.*

## What the consensus term and the deployment prior do (drop 0.5, complete graph)

{chr(10).join(side_rows)}

- Consensus (κ = 2 1/s) against local integration only (κ = 0): {local_vs}.
- With the others unknown until a first message arrives (`deployment_known: false`), a robot
  stays out of an agent's model until a message of it gets through, and the heat it removes
  meanwhile is missed (uav_1 starts on POI 2, at (1.25, 2.25)); the consensus averages that
  error rather than removing it. Against known starts: {cold_vs}.

## Supplement: an agent that cannot hear everyone

On the chain graph uav_0 - uav_1 - uav_2 (no drops), the ends never hear each other, so each
misses the other's visits in its local integration; only the consensus through uav_1 brings
that news. One run each (deterministic), seed {args.seeds[0]}, {args.duration:g} s:

{chr(10).join(chain_rows)}

With κ = 2 1/s the mean error of uav_0 {_change(e0[0], e2[0])}, that of uav_2
{_change(e0[2], e2[2])}, and that of the middle agent, which hears both ends and integrates the
true dynamics, {_change(e0[1], e2[1], 3)}: the consensus averages, and pulls the informed agent
towards the uninformed ones. A dynamic *average* consensus tracks the mean of the agents'
local integrations, which is the true map only when every local integration is; the news of
a visit is not spread as such. The two runs' trajectories differ, so their coverage columns
compare two different runs rather than isolate the consensus. Relaying the curves over the
graph, or weighting the consensus by the age of each agent's news of each POI, are next steps
this suggests; neither is implemented here.

## Limits

The consensus is checked, not proved, beyond one case: its gain bound is the exact stability
condition for a fixed undirected graph with one delay on every link and every message delivered
(`model.md`, "Without a ground station"); with drops, a delay matrix, a `range` graph or a
`broadcast_period` above 1 it is a guard, and these runs measure the estimate error instead. A
dynamic average consensus converges to the mean of the agents' local integrations, which is the
true map only when every agent knows every robot's motion (the chain graph above shows the
difference). The figures are {len(args.seeds)} seeds of one scenario, {args.duration:g} s each: a setting's mean resolves
only differences larger than its seed-to-seed spread.
"""


def _commit() -> str | None:
    """The checkout's commit, with ``+changes`` when its tracked files differ from it."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+changes" if dirty.strip() else "")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="episode length [s]")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--doc", default=str(ROOT / "docs" / "decentralised.md"))
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures" / "decentralised"))
    args = ap.parse_args(argv)
    figures = Path(args.figures)
    figures.mkdir(parents=True, exist_ok=True)
    todo = tasks(args.duration, args.seeds)
    t0 = time.perf_counter()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            runs = list(pool.map(run_cell, todo))
    else:
        runs = []
        for k, task in enumerate(todo):
            runs.append(run_cell(task))
            print(f"[{k + 1}/{len(todo)}] {task['cell']} seed {task['seed']}:"
                  f" {runs[-1]['wall_time']:.1f} s", flush=True)
    wall = time.perf_counter() - t0
    summary = summarise(runs)
    figs = [_plot_estimates(runs, figures), _plot_metrics(summary, figures)]
    slim = [{k: v for k, v in r.items() if k != "series"} for r in runs]
    (figures / "results.json").write_text(json.dumps(
        {"settings": {"scenario": SCENARIO, "duration": args.duration, "seeds": args.seeds,
                      "drops": DROPS, "wall_time_s": wall, "commit": _commit()},
         "summary": summary, "runs": slim}, indent=1))
    doc = Path(args.doc)
    text = write_markdown(summary, runs, args, wall, figs)
    old = doc.read_text(encoding="utf-8") if doc.exists() else ""
    mark = "<!-- central_study.py: price of decentralisation (generated) -->"
    if mark in old:  # the section scripts/central_study.py writes stays
        text = text.rstrip("\n") + "\n\n" + mark + old.split(mark, 1)[1]
    doc.write_text(text)
    print(f"written {args.doc} and {figures}/ ({wall / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
