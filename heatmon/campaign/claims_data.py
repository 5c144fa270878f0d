"""The data layer of the claims table: the cell means, trends and corrected pairwise
results a claim reads (:mod:`heatmon.campaign.claims` builds the rows from them)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["CLAIM_COLUMNS", "PAPER_INTERACTIONS", "PAPER_METRICS", "Row", "controller_names",
           "lines_cross"]

CLAIM_COLUMNS = ("id", "source", "claim", "paper", "campaign", "holds")
PAPER_METRICS = ("T_f", "T_n", "T_o", "V")
# the paper's interactions: F, the p it prints, the bound a p must meet, the shape
PAPER_INTERACTIONS: dict[str, tuple[float, str, float, str]] = {
    "T_f": (6.43, "p < 0.01", 0.01, "disordinal"),
    "T_n": (4.19, "p = 0.01", 0.01, "ordinal, greater change for PTF"),
    "T_o": (4.61, "p < 0.01", 0.01, "ordinal, less marked change for PTF"),
    "V": (43.03, "p < 0.01", 0.01, "ordinal, greater change for PTF"),
}


@dataclass
class _Data:
    df: pd.DataFrame
    anova: pd.DataFrame
    effects: pd.DataFrame
    ks: pd.DataFrame
    nmpc: str
    ptf: str
    m_levels: list
    alpha: float
    pcol: str = "p_holm"
    method: str = "Holm"


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    return f"{x:.{digits}g}"


def _fp(p: float | None) -> str:
    if p is None or not np.isfinite(p):
        return "p n/a"
    return f"p = {p:.2g}" if p >= 1e-3 else f"p = {p:.1e}"


def controller_names(df: pd.DataFrame, nmpc: str | None = None,
                     ptf: str | None = None) -> tuple[str | None, str | None]:
    """The NMPC and PTF levels of the controller factor.

    Given names are kept; otherwise a level named ``nmpc`` / ``ptf``, else the first level
    whose policy spec is ``nmpc`` / ``ptf`` (a sensitivity design may name them
    ``nmpc_kv2``, ``ptf_v06``). None when there is none.
    """
    names = sorted(map(str, df["controller"].dropna().unique()))

    def pick(given: str | None, spec: str) -> str | None:
        if given is not None:
            return given if given in names else None
        if spec in names:
            return spec
        if "policy" in df.columns:
            hit = sorted(map(str, df.loc[df["policy"].astype(str) == spec,
                                         "controller"].unique()))
            if hit:
                return hit[0]
        return None

    return pick(nmpc, "nmpc"), pick(ptf, "ptf")


def _cell_mean(d: _Data, metric: str, ctrl: str, m: Any) -> float:
    x = d.df[(d.df["controller"].astype(str) == ctrl) & (d.df["M"] == m)][metric].dropna()
    return float(x.mean()) if len(x) else float("nan")


def _trend(d: _Data, metric: str, ctrl: str) -> float:
    return _cell_mean(d, metric, ctrl, d.m_levels[-1]) - _cell_mean(d, metric, ctrl,
                                                                      d.m_levels[0])


def _ctrl_pair(d: _Data, metric: str, m: Any) -> tuple[float, float, float] | None:
    """(NMPC mean, PTF mean, p_adj) of the controllers' comparison within M = m."""
    e = d.effects
    if e is None or e.empty:
        return None
    e = e[(e["metric"] == metric) & (e["compare"] == "controller") & (e["level"] == m)]
    for _, r in e.iterrows():
        if str(r["A"]) == d.nmpc and str(r["B"]) == d.ptf:
            return float(r["mean_A"]), float(r["mean_B"]), float(r[d.pcol])
        if str(r["A"]) == d.ptf and str(r["B"]) == d.nmpc:
            return float(r["mean_B"]), float(r["mean_A"]), float(r[d.pcol])
    return None


def _m_pairs(d: _Data, metric: str, ctrl: str) -> list[tuple[Any, Any, float, float, float]]:
    """(M_a, M_b, mean_a, mean_b, p_adj) of every M pair within one controller."""
    e = d.effects
    if e is None or e.empty:
        return []
    e = e[(e["metric"] == metric) & (e["compare"] == "M") & (e["level"].astype(str) == ctrl)]
    return [(r["A"], r["B"], float(r["mean_A"]), float(r["mean_B"]), float(r[d.pcol]))
            for _, r in e.iterrows()]


def _interaction(d: _Data, metric: str) -> tuple[float, float] | None:
    a = d.anova
    if a is None or a.empty:
        return None
    r = a[(a["metric"] == metric) & (a["effect"] == "controller:M")]
    return (float(r["F"].iloc[0]), float(r["p"].iloc[0])) if len(r) else None


def _has(d: _Data, metric: str) -> bool:
    return metric in d.df.columns and bool(d.df[metric].notna().any())


Row = dict[str, Any]


def lines_cross(gaps: Any) -> bool:
    """Whether two interaction lines cross within the range of the factor: their
    differences at the levels (``gaps``, in level order) take both signs. Lines that touch
    at a level without changing sides do not cross."""
    g = np.asarray(gaps, float)
    return bool(np.any(g > 0) and np.any(g < 0))


def _row(cid: str, source: str, claim: str, paper: str, campaign: str,
         holds: bool | None) -> Row:
    return {"id": cid, "source": source, "claim": claim, "paper": paper,
            "campaign": campaign, "holds": holds}
