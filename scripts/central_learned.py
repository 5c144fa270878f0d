"""The learned team's rows of the price-of-decentralisation study (``central_study.py``):
its heat cost beside the decentralised NMPC, the centralised NMPC and the PTF on the V-C
scenarios and the random three-UAV scenarios, and the headline section that
``central_study.py`` writes into docs/decentralised.md between its markers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

LEVELS = ("5", "7", "9", "all")


def _in(level: str, scenario: str) -> bool:
    return level == "all" or scenario.startswith(f"team_M{level}_")


def comparison(rows: list[dict[str, Any]], learned: str, ratio: Any) -> dict[str, Any]:
    """Heat costs of ``learned`` (a ``learned:PATH`` policy) and the three controllers.

    ``ratio(a, b)`` is the paired geometric-mean ratio with its interval
    (``central_study.ratio_interval``). Returns ``{"vc": {scenario: {policy: cost}},
    "random": {level: {"n", "mean": {policy: cost}, "below": {policy: wins},
    "ratio": {policy: (g, lo, hi)}}}}``; the random levels count only the scenarios every
    controller ran.
    """
    ok = [r for r in rows if "error" not in r]
    pols = ("nmpc", "central", "ptf", learned)
    vc: dict[str, dict[str, float]] = {}
    for r in ok:
        if r["group"] == "V-C" and r["policy"] in pols:
            vc.setdefault(r["scenario"], {})[r["policy"]] = r["heat_cost"]
    by = {(r["scenario"], r["policy"]): r["heat_cost"] for r in ok if r["group"] == "random"}
    scen = sorted(s for s in {s for s, _ in by} if all((s, p) in by for p in pols))
    rand: dict[str, Any] = {}
    for level in LEVELS:
        names = [s for s in scen if _in(level, s)]
        if not names:
            continue
        cost = {p: np.array([by[(s, p)] for s in names]) for p in pols}
        rand[level] = {
            "n": len(names), "mean": {p: float(c.mean()) for p, c in cost.items()},
            "below": {p: int(np.sum(cost[learned] < cost[p])) for p in pols[:3]},
            "ratio": {p: ratio(cost[learned], cost[p]) for p in pols[:3]}}
    return {"vc": vc, "random": rand}


def learned_lines(cmp: dict[str, Any], learned: str) -> list[str]:
    """The markdown table of the learned team against the three controllers."""
    path = learned.removeprefix("learned:")
    out = [("| scenarios | learned | decentralised NMPC | centralised NMPC | PTF |"
            " learned / dec. NMPC | learned / PTF | learned below dec. NMPC / PTF |"),
           "|---|---|---|---|---|---|---|---|"]
    for sc, c in cmp["vc"].items():
        if learned not in c or not all(p in c for p in ("nmpc", "central", "ptf")):
            continue
        out.append(f"| {sc} | **{c[learned]:.0f}** | {c['nmpc']:.0f} | {c['central']:.0f} |"
                   f" {c['ptf']:.0f} | {c[learned] / c['nmpc']:.2f} |"
                   f" {c[learned] / c['ptf']:.2f} |"
                   f" {'yes' if c[learned] < c['nmpc'] else 'no'} /"
                   f" {'yes' if c[learned] < c['ptf'] else 'no'} |")
    for level, d in cmp["random"].items():
        m = d["mean"]
        tag = "random, all M" if level == "all" else f"random, M = {level}"
        g = {p: d["ratio"][p] for p in ("nmpc", "ptf")}
        out.append(f"| {tag} ({d['n']}, mean) | **{m[learned]:.0f}** | {m['nmpc']:.0f} |"
                   f" {m['central']:.0f} | {m['ptf']:.0f} |"
                   f" {m[learned] / m['nmpc']:.2f} (geo. {g['nmpc'][0]:.2f}"
                   f" [{g['nmpc'][1]:.2f}, {g['nmpc'][2]:.2f}]) |"
                   f" {m[learned] / m['ptf']:.2f} (geo. {g['ptf'][0]:.2f}"
                   f" [{g['ptf'][1]:.2f}, {g['ptf'][2]:.2f}]) |"
                   f" {d['below']['nmpc']}/{d['n']} / {d['below']['ptf']}/{d['n']} |")
    out += ["", (f"`{path}`: one policy shared by the three UAVs, each acting on its own"
                 " observation (POIs and teammates as tokens); trained by"
                 " `scripts/rl_team.py` ([learned.md](learned.md), rung 6). Ratios: of the"
                 " means, and the geometric mean of the paired ratios with its 95 % bootstrap"
                 " interval."), ""]
    return out


def verdict(cmp: dict[str, Any], learned: str) -> str:
    """Whether the learned team is below both the NMPC and the PTF on ``three_uav_kd1``
    and on the mean of the random scenarios, in one sentence."""
    kd1 = cmp["vc"].get("three_uav_kd1", {})
    allm = cmp["random"].get("all", {}).get("mean", {})
    if learned not in kd1 or learned not in allm:
        return "The learned team has no complete set of runs here."
    ok = [kd1[learned] < min(kd1["nmpc"], kd1["ptf"]),
          allm[learned] < min(allm["nmpc"], allm["ptf"])]
    where = ("on `three_uav_kd1` and on the mean of the random scenarios" if all(ok) else
             "on `three_uav_kd1` only" if ok[0] else
             "on the mean of the random scenarios only" if ok[1] else
             "neither on `three_uav_kd1` nor on the mean of the random scenarios")
    return (f"The learned team's heat cost is below both the decentralised NMPC's and the"
            f" PTF's {where}.")


def write_section(doc: Path, text: str, begin: str, end: str) -> None:
    """Put ``text`` between the markers ``begin`` and ``end`` of ``doc`` (appended with
    them at the end when they are absent); the rest of the file is kept."""
    block = f"{begin}\n{text.rstrip()}\n{end}\n"
    old = doc.read_text(encoding="utf-8") if doc.exists() else ""
    if begin in old and end in old:
        head, rest = old.split(begin, 1)
        tail = rest.split(end, 1)[1].lstrip("\n")
        new = head + block + ("\n" + tail if tail else "")
    else:
        new = old.rstrip("\n") + ("\n\n" if old else "") + block
    doc.write_text(new, encoding="utf-8")
