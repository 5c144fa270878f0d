"""Batteries and charging: the ``three_uav_battery`` scenario under the NMPC and the PTF.

For each policy (and, with ``--cbf-only``, also with the hand-over rule off so that the
energy row alone brings the robots home) run the scenario once (seed 0) and record, every
control period, the robots' positions, energies and charging flags. Writes to ``--out``:

* ``battery_paths.png``: the paths over the map with the POIs and the station;
* ``battery_energy.png``: every robot's energy over time, with the reserve, the hand-over
  thresholds and the periods spent charging;
* ``battery_results.json``: per run T_f, T_n, T_o, V, the heat cost (integral of
  xi^T H xi), the least energy, charging sessions, robots that ran out, QP interventions
  of the energy row, QP failures and the measured violations of every kind.

Usage::

    .venv/bin/python scripts/battery_figures.py --out docs/figures            # 150 s, about 2 min
    .venv/bin/python scripts/battery_figures.py --duration 60 --cbf-only
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

import heatmon_env
from agents import make_policy
from agents.charging import handover_settings
from heatmon_env import load_scenario
from heatmon_env.energy import ABSENT_POSITION
from heatmon_env.metrics import compute_metrics

CONFIG = "three_uav_battery"


def run(policy: str, duration: float, handover: bool, seed: int = 0) -> dict:
    """One episode; the logged arrays and the figures of merit."""
    sc = load_scenario(CONFIG, duration=duration, **{"energy.handover.enabled": handover})
    team = make_policy(policy, sc.agent_names)
    env = heatmon_env.parallel_env(sc, action_mode=team.action_mode)
    obs, infos = env.reset(seed=seed)
    team.reset(env, seed=seed)
    w = env.world
    t, p, v, energy, charging, cost = [w.t], [w.team.p.copy()], [w.team.v.copy()], \
        [w.battery.E.copy()], [w.battery.charging.copy()], 0.0
    while env.agents:
        obs, _, _, _, infos = env.step(team.act(obs, infos))
        t.append(w.t)
        p.append(w.team.p.copy())
        v.append(w.team.v.copy())
        energy.append(w.battery.E.copy())
        charging.append(w.battery.charging.copy())
        cost += env._last_step.cost
    t, p, v = np.array(t), np.array(p), np.array(v)
    m = compute_metrics(t, p[:, :, :2], v[:, :, :2], w.poi_xy, sc.coverage_radius)
    st = w.safety.stats.as_dict()
    bat = st["battery"]
    label = policy + ("" if handover else " (energy row only)")
    return {
        "label": label, "t": t, "p": p, "energy": np.array(energy),
        "charging": np.array(charging),
        "result": {"policy": policy, "handover": handover, "duration": duration,
                   "T_f": m.T_f, "T_n": m.T_n, "T_o": m.T_o, "V": m.V, "heat_cost": cost,
                   "min_energy": bat["min_energy"], "charges": bat["charges"],
                   "depleted": bat["depleted"],
                   "energy_interventions": st.get("energy_interventions"),
                   "qp_interventions": st["interventions"], "qp_failures": st["failures"],
                   "physics_steps": st["steps"], "violations": st["violations"],
                   "min_distance": st["min_distance"]}}


def _paths(runs: list[dict], sc, out: Path) -> None:
    fig = Figure(figsize=(4.2 * len(runs), 6.0))
    e = sc.energy
    for i, r in enumerate(runs):
        ax = fig.add_subplot(1, len(runs), i + 1)
        for s in e.stations:
            ax.add_patch(Circle(s.position, s.radius, color="tab:green", alpha=0.25, lw=0))
            ax.plot(*s.position, "s", color="tab:green", ms=6)
        for x, y in np.asarray(sc.pois.positions, float):
            ax.plot(x, y, "k+", ms=8)
            ax.add_patch(Circle((x, y), sc.coverage_radius, fill=False, color="k", lw=0.6))
        for j, name in enumerate(sc.agent_names):
            xy = r["p"][:, j, :2].copy()
            xy[(xy == ABSENT_POSITION[:2]).all(axis=1)] = np.nan
            ax.plot(xy[:, 0], xy[:, 1], "-", lw=0.6, color=f"C{j}", label=name)
        ax.set_xlim(0, sc.area.lx)
        ax.set_ylim(0, sc.area.ly)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(r["label"], fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "battery_paths.png", dpi=110)


def _energy(runs: list[dict], sc, out: Path) -> None:
    e = sc.energy
    fig = Figure(figsize=(8.0, 2.4 * len(runs)))
    for i, r in enumerate(runs):
        ax = fig.add_subplot(len(runs), 1, i + 1)
        for j, name in enumerate(sc.agent_names):
            ax.plot(r["t"], r["energy"][:, j], color=f"C{j}", lw=1.0, label=name)
            ch = r["charging"][:, j]
            ax.fill_between(r["t"], 0, e.capacity, where=ch, color=f"C{j}", alpha=0.12, lw=0)
        ax.axhline(e.reserve, color="k", lw=0.8, ls=":", label="reserve")
        h = handover_settings(sc)
        if h.enabled and r["result"]["handover"]:
            for f in (h.low, h.full):
                ax.axhline(f * e.capacity, color="grey", lw=0.6, ls="--")
        ax.set_ylim(0, e.capacity * 1.05)
        ax.set_ylabel("E [J]")
        ax.set_title(r["label"], fontsize=9)
        if i == 0:
            ax.legend(fontsize=7, ncol=4, loc="lower left")
    ax.set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / "battery_energy.png", dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=150.0)
    ap.add_argument("--out", type=Path, default=Path("runs/figures"))
    ap.add_argument("--cbf-only", action="store_true",
                    help="also run each policy with the hand-over rule off")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    runs = [run(pol, args.duration, True) for pol in ("nmpc", "ptf")]
    if args.cbf_only:
        runs += [run(pol, args.duration, False) for pol in ("nmpc", "ptf")]
    sc = load_scenario(CONFIG)
    _paths(runs, sc, args.out)
    _energy(runs, sc, args.out)
    (args.out / "battery_results.json").write_text(
        json.dumps([r["result"] for r in runs], indent=1) + "\n")
    for r in runs:
        res = r["result"]
        print(f"{r['label']:28s} T_f {res['T_f']:.2f}  T_n {res['T_n']:.3f}  T_o {res['T_o']:.3f}"
              f"  V {res['V']:.3f}  cost {res['heat_cost']:.0f}  min E {res['min_energy']:.2f}"
              f"  charges {res['charges']}  depleted {res['depleted']}"
              f"  failures {res['qp_failures']}  violations {res['violations']}")


if __name__ == "__main__":
    main()
