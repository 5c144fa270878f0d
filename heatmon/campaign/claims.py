"""Every claim of Sec. VII and of the abstract, checked on a campaign's results.

:func:`claims_table` lists each statement of the paper's comparison (each interaction
with its F and p, each pairwise result, the normality test, "lower V", "smoother",
"outperforms along the considered metrics"), the paper's figure, this campaign's and
whether the claim holds here. It is a pure function of the tables :func:`analyze`
computes (the ANOVA, the Holm-corrected simple main effects, the KS tests), so the
table in ``report.md`` is produced, never written by hand.

Reading of the claims
---------------------
* The M trend of a controller is the change of its cell mean from the smallest M to the
  largest (5 to 9). An interaction is *disordinal* when the two controllers' trends have
  opposite signs, *ordinal* when they have the same sign; "a greater change for PTF"
  means ``|trend(PTF)| > |trend(NMPC)|``.
* A pairwise claim uses the simple main effects: controllers within one M (paired t on the
  shared scenarios), M levels within one controller (Welch t), Holm-corrected over the
  comparisons of one metric. "Differs" is ``p_holm < alpha``; "the same" is
  ``p_holm >= alpha`` (no significant difference, which is not a proof of equality).
  "Changes with M" is: some pair of M levels differs.
* A p-value the paper bounds (``p < 0.01``) holds when the campaign's p is below that
  bound; the interactions' F values are reported side by side, not tested.
* The smoothness claim uses the metric ``A`` (time-mean ``||a_xy||``,
  :mod:`heatmon_env.metrics`): the NMPC is smoother at an M when its ``A`` is lower and
  the difference significant.
* "Outperforms along the considered metrics" (abstract): for each of T_f, T_o (lower is
  better) and T_n (higher is better) the NMPC is not significantly worse at any M and
  significantly better at one M at least; the overall row holds when all three do.
* "Lower robot velocities" (abstract): the NMPC's V is lower on the paired scenarios of
  all M levels (paired t-test over every shared scenario).

``holds`` is True, False, or None when the data cannot decide (a metric or a level
missing).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["CLAIM_COLUMNS", "claims_summary", "claims_table", "controller_names"]

log = logging.getLogger(__name__)

CLAIM_COLUMNS = ("id", "source", "claim", "paper", "campaign", "holds")
PAPER_METRICS = ("T_f", "T_n", "T_o", "V")
# the paper's interactions: F, the p it prints, the bound a p must meet, the shape
PAPER_INTERACTIONS: dict[str, tuple[float, str, float, str]] = {
    "T_f": (6.43, "p < 0.01", 0.01, "disordinal"),
    "T_n": (4.19, "p = 0.01", 0.05, "ordinal, greater change for PTF"),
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
    """(NMPC mean, PTF mean, p_holm) of the controllers' comparison within M = m."""
    e = d.effects
    if e is None or e.empty:
        return None
    e = e[(e["metric"] == metric) & (e["compare"] == "controller") & (e["level"] == m)]
    for _, r in e.iterrows():
        if str(r["A"]) == d.nmpc and str(r["B"]) == d.ptf:
            return float(r["mean_A"]), float(r["mean_B"]), float(r["p_holm"])
        if str(r["A"]) == d.ptf and str(r["B"]) == d.nmpc:
            return float(r["mean_B"]), float(r["mean_A"]), float(r["p_holm"])
    return None


def _m_pairs(d: _Data, metric: str, ctrl: str) -> list[tuple[Any, Any, float, float, float]]:
    """(M_a, M_b, mean_a, mean_b, p_holm) of every M pair within one controller."""
    e = d.effects
    if e is None or e.empty:
        return []
    e = e[(e["metric"] == metric) & (e["compare"] == "M") & (e["level"].astype(str) == ctrl)]
    return [(r["A"], r["B"], float(r["mean_A"]), float(r["mean_B"]), float(r["p_holm"]))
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


def _row(cid: str, source: str, claim: str, paper: str, campaign: str,
         holds: bool | None) -> Row:
    return {"id": cid, "source": source, "claim": claim, "paper": paper,
            "campaign": campaign, "holds": holds}


def _ks_claim(d: _Data) -> list[Row]:
    ks = d.ks
    if ks is None or ks.empty:
        return [_row("ks", "Sec. VII", "all data pass the one-sample KS test",
                     "all cells pass", "n/a", None)]
    k = ks[ks["metric"].isin(PAPER_METRICS)]
    tested = k[k["p"].notna()]
    fail = tested[tested["p"] < d.alpha]
    names = ", ".join(f"{r.controller}/M={r.M}/{r.metric}" for r in fail.itertuples())
    return [_row("ks", "Sec. VII", "all data pass the one-sample KS test (T_f, T_n, T_o, V)",
                 "all cells pass", f"{len(tested) - len(fail)} of {len(tested)} cells pass"
                 + (f" (failing: {names})" if names else ""),
                 bool(len(fail) == 0) if len(tested) else None)]


def _interaction_claims(d: _Data) -> list[Row]:
    rows = []
    for metric, (f_paper, p_paper, bound, shape) in PAPER_INTERACTIONS.items():
        it = _interaction(d, metric) if _has(d, metric) else None
        if it is None:
            rows.append(_row(f"{metric}.interaction", "Sec. VII",
                             f"{metric}: significant controller x M interaction",
                             f"F = {f_paper}, {p_paper}", "n/a", None))
            rows.append(_row(f"{metric}.shape", "Sec. VII", f"{metric}: interaction {shape}",
                             shape, "n/a", None))
            continue
        f, p = it
        rows.append(_row(f"{metric}.interaction", "Sec. VII",
                         f"{metric}: significant controller x M interaction",
                         f"F = {f_paper}, {p_paper}", f"F = {f:.3g}, {_fp(p)}",
                         bool(p < bound)))
        tn, tp = _trend(d, metric, d.nmpc), _trend(d, metric, d.ptf)
        lo, hi = d.m_levels[0], d.m_levels[-1]
        text = f"M {lo}->{hi}: NMPC {tn:+.3g}, PTF {tp:+.3g}"
        if not (np.isfinite(tn) and np.isfinite(tp)):
            holds = None
        elif shape == "disordinal":
            holds = bool(np.sign(tn) != np.sign(tp) and tn != 0 and tp != 0)
        else:
            same = bool(np.sign(tn) == np.sign(tp))
            if "greater change for PTF" in shape:
                holds = same and abs(tp) > abs(tn)
            else:
                holds = same and abs(tp) < abs(tn)
        if holds is not None:
            kind = "disordinal" if np.sign(tn) != np.sign(tp) else "ordinal"
            text += f" ({kind})"
        rows.append(_row(f"{metric}.shape", "Sec. VII", f"{metric}: interaction {shape}",
                         shape, text, holds))
    return rows


def _pair_text(d: _Data, metric: str, m: Any) -> tuple[str, tuple | None]:
    pr = _ctrl_pair(d, metric, m)
    if pr is None:
        return "n/a", None
    n, p_, ph = pr
    return f"M={m}: NMPC {_fmt(n)} vs PTF {_fmt(p_)}, {_fp(ph)} (Holm)", pr


def _controller_claim(d: _Data, cid: str, claim: str, paper: str, metric: str, ms: list,
                      test: Callable[[float, float, float], bool],
                      source: str = "Sec. VII") -> Row:
    if not _has(d, metric):
        return _row(cid, source, claim, paper, "n/a", None)
    texts, ok = [], []
    for m in ms:
        t, pr = _pair_text(d, metric, m)
        texts.append(t)
        ok.append(None if pr is None else bool(test(*pr)))
    holds = None if None in ok or not ok else all(ok)
    return _row(cid, source, claim, paper, "; ".join(texts), holds)


def _m_claim(d: _Data, cid: str, claim: str, paper: str, metric: str, ctrls: list[str],
             want_change: bool, bound: float | None = None,
             direction: int = 0) -> Row:
    """M levels within each controller: some pair differs (``want_change``) or none."""
    if not _has(d, metric):
        return _row(cid, "Sec. VII", claim, paper, "n/a", None)
    texts, ok = [], []
    thr = d.alpha if bound is None else bound
    lo, hi = d.m_levels[0], d.m_levels[-1]
    for c in ctrls:
        pairs = _m_pairs(d, metric, c)
        if not pairs:
            texts.append(f"{c}: n/a")
            ok.append(None)
            continue
        pmin = min(p for *_, p in pairs)
        changed = pmin < thr
        trend = _trend(d, metric, c)
        good = changed == want_change
        if want_change and direction:
            ext = [p for a, b, *_x, p in pairs if {a, b} == {lo, hi}]
            good = bool(ext and ext[0] < thr and np.sign(trend) == direction)
        texts.append(f"{c}: M {lo}->{hi} {trend:+.3g}, smallest {_fp(pmin)} (Holm)")
        ok.append(bool(good))
    holds = None if None in ok or not ok else all(ok)
    return _row(cid, "Sec. VII", claim, paper, "; ".join(texts), holds)


def _outperforms(d: _Data) -> list[Row]:
    rows, verdicts = [], []
    for metric, better in (("T_f", -1), ("T_n", +1), ("T_o", -1)):
        if not _has(d, metric):
            rows.append(_row(f"abstract.outperforms.{metric}", "abstract",
                             f"NMPC outperforms PTF on {metric}", "", "n/a", None))
            verdicts.append(None)
            continue
        texts, worse, wins, missing = [], False, 0, False
        for m in d.m_levels:
            t, pr = _pair_text(d, metric, m)
            texts.append(t)
            if pr is None:
                missing = True
                continue
            n, p_, ph = pr
            sig = ph < d.alpha
            if sig and np.sign(n - p_) == -better:
                worse = True
            if sig and np.sign(n - p_) == better:
                wins += 1
        holds = None if missing else (not worse and wins > 0)
        verdicts.append(holds)
        what = "lower" if better < 0 else "higher"
        rows.append(_row(f"abstract.outperforms.{metric}", "abstract",
                         f"NMPC outperforms PTF on {metric} ({what} is better): never"
                         " significantly worse, significantly better at some M",
                         "outperforms", "; ".join(texts), holds))
    overall = None if None in verdicts else all(verdicts)
    rows.insert(0, _row("abstract.outperforms", "abstract",
                        "NMPC outperforms the baseline along the considered metrics"
                        " (T_f, T_n, T_o)", "outperforms",
                        f"{sum(bool(v) for v in verdicts)} of {len(verdicts)} metrics",
                        overall))
    return rows


def _overall_v(d: _Data) -> Row:
    from scipy import stats

    claim = "NMPC attains lower robot velocities (V, paired over all scenarios)"
    if not _has(d, "V") or "replicate" not in d.df.columns:
        return _row("abstract.lower_V", "abstract", claim, "lower V", "n/a", None)
    df = d.df
    a = df[df["controller"].astype(str) == d.nmpc][["M", "replicate", "V"]]
    b = df[df["controller"].astype(str) == d.ptf][["M", "replicate", "V"]]
    m = a.merge(b, on=["M", "replicate"]).dropna()
    if len(m) < 2:
        return _row("abstract.lower_V", "abstract", claim, "lower V", "n/a", None)
    res = stats.ttest_rel(m["V_x"], m["V_y"])
    n, p_ = float(m["V_x"].mean()), float(m["V_y"].mean())
    return _row("abstract.lower_V", "abstract", claim, "lower V",
                f"NMPC {n:.3g} vs PTF {p_:.3g} m/s over {len(m)} pairs, {_fp(res.pvalue)}",
                bool(res.pvalue < d.alpha and n < p_))


def claims_table(df: pd.DataFrame, anova: pd.DataFrame, effects: pd.DataFrame,
                 ks: pd.DataFrame | None = None, alpha: float = 0.05,
                 nmpc: str | None = None, ptf: str | None = None) -> pd.DataFrame:
    """The claims of Sec. VII and of the abstract, each with the paper's and this
    campaign's figure and whether it holds (see the module docstring for the reading).

    Parameters
    ----------
    df : DataFrame
        One row per run: ``controller``, ``M``, ``replicate`` (the pairing), the metrics
        (``T_f, T_n, T_o, V`` and, for the smoothness claim, ``A``), optionally ``policy``.
    anova : DataFrame
        :func:`heatmon.campaign.anova_table` (``metric, effect, F, p``).
    effects : DataFrame
        The concatenated :func:`heatmon.campaign.simple_main_effects` of the metrics.
    ks : DataFrame, optional
        :func:`heatmon.campaign.ks_per_cell`.
    alpha : float
        Significance level (the paper's 0.05).
    nmpc, ptf : str, optional
        The controller levels compared (see :func:`controller_names`).

    Returns
    -------
    DataFrame
        ``id, source, claim, paper, campaign, holds`` (``holds``: True, False or None).
        Empty when the data lack an NMPC or a PTF level.
    """
    import pandas as pd

    n_name, p_name = controller_names(df, nmpc, ptf)
    if n_name is None or p_name is None or df["M"].nunique() < 2:
        log.info("claims: no NMPC and PTF levels over two M levels; no claims table")
        return pd.DataFrame(columns=list(CLAIM_COLUMNS))
    d = _Data(df=df, anova=anova, effects=effects, ks=ks, nmpc=n_name, ptf=p_name,
              m_levels=sorted(df["M"].unique().tolist()), alpha=alpha)
    lo, rest = d.m_levels[0], d.m_levels[1:]
    big = [m for m in d.m_levels if m != lo]
    same = lambda n, p_, ph: ph >= alpha
    nmpc_lower = lambda n, p_, ph: ph < alpha and n < p_
    rows: list[Row] = []
    rows += _ks_claim(d)
    rows += _interaction_claims(d)
    rows.append(_controller_claim(
        d, "T_f.ctrl_M5", f"T_f: controllers differ at M = {lo}",
        "p < 0.01", "T_f", [lo], lambda n, p_, ph: ph < 0.01))
    rows.append(_controller_claim(
        d, "T_f.ctrl_large_M", "T_f: controllers perform the same at M = "
        + ", ".join(map(str, rest)) + " (T_f differs only at M = 5)", "no difference", "T_f",
        rest, same))
    rows.append(_m_claim(d, "T_n.M", "T_n: changes with M in both controllers",
                         "p < 0.01", "T_n", [d.nmpc, d.ptf], True, bound=0.01))
    rows.append(_controller_claim(
        d, "T_n.ctrl", "T_n: influenced only by the number of POIs (no controller"
        " difference at any M)", "only M matters", "T_n", d.m_levels, same))
    rows.append(_controller_claim(
        d, "T_o.ctrl_large_M", "T_o: NMPC more homogeneous (lower) at M = "
        + ", ".join(map(str, big)), "significant, NMPC lower", "T_o", big, nmpc_lower))
    rows.append(_controller_claim(
        d, "T_o.ctrl_M5", f"T_o: equal homogeneity at M = {lo}", "no difference", "T_o",
        [lo], same))
    rows.append(_m_claim(d, "T_o.M", "T_o: changes with M in both controllers",
                         "significant", "T_o", [d.nmpc, d.ptf], True))
    rows.append(_controller_claim(
        d, "V.ctrl_large_M", "V: NMPC lower at M = " + ", ".join(map(str, big)),
        "significant, NMPC lower", "V", big, nmpc_lower))
    rows.append(_controller_claim(
        d, "V.ctrl_M5", f"V: similar at M = {lo} (PTF gains tuned for it)", "no difference",
        "V", [lo], same))
    rows.append(_m_claim(d, "V.M_ptf", "V: PTF's V rises notably with M",
                         f"significant increase M {lo}->{d.m_levels[-1]}", "V", [d.ptf],
                         True, direction=+1))
    rows.append(_controller_claim(
        d, "A.smoother", "NMPC attains smoother velocities (lower A = mean ||a_xy||)"
        " at every M", "smoother", "A", d.m_levels, nmpc_lower))
    rows += _outperforms(d)
    rows.append(_overall_v(d))
    out = pd.DataFrame(rows, columns=list(CLAIM_COLUMNS))
    out["holds"] = pd.Series([None if h is None else bool(h) for h in out["holds"]],
                             dtype=object, index=out.index)
    return out


def claims_summary(claims: pd.DataFrame) -> str:
    """One line: how many claims hold, do not, and cannot be decided, naming the failing."""
    if claims is None or claims.empty:
        return "Claims: no NMPC / PTF comparison over two M levels or more in these results."
    h = claims["holds"]
    yes = int((h == True).sum())
    no_ids = list(claims.loc[h == False, "id"])
    undecided = int(h.isna().sum())
    text = f"Claims of Sec. VII and the abstract: {yes} of {len(claims)} hold, {len(no_ids)} do not"
    if undecided:
        text += f", {undecided} cannot be decided"
    if no_ids:
        text += " (not holding: " + ", ".join(no_ids) + ")"
    return text + "."
