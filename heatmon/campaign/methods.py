"""The other analyses of a campaign a reader may prefer to the paper's: pure functions of a
DataFrame with one row per run, shaped as :mod:`heatmon.campaign.stats`' tables so the claims
can be checked under each (:mod:`heatmon.campaign.sensitivity`).

* :func:`split_plot_anova`: the two controllers run on the same scenarios, so a scenario is
  a block: M varies between scenarios, the controller within one. The split-plot
  (repeated-measures) ANOVA tests M against the scatter between scenarios and the
  controller and the interaction against the scatter of the paired differences; the paper's
  two-way ANOVA (:func:`heatmon.campaign.stats.two_way_anova`) treats the 180 runs as
  independent.
* :func:`corrected_effects`: the simple main effects with another multiple-comparison
  correction of the same family (Bonferroni beside the paper's Holm).
* :func:`tukey_effects`: the same comparisons by Tukey's HSD over the six cells
  (independent groups, the classic post-hoc test of a two-way ANOVA).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .stats import levels

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["corrected_effects", "split_plot_anova", "tukey_effects"]


def _one_way(values: np.ndarray, groups: np.ndarray) -> tuple[float, float, int, int, float]:
    """(F, p, df_between, df_within, MS_within) of a one-way ANOVA of ``values``."""
    from scipy import stats

    labels = sorted(set(groups.tolist()))
    parts = [values[groups == g] for g in labels]
    n, k = len(values), len(parts)
    ss_w = float(sum(((x - x.mean()) ** 2).sum() for x in parts))
    ms_w = ss_w / (n - k) if n > k else float("nan")
    grand = values.mean()
    ss_b = float(sum(len(x) * (x.mean() - grand) ** 2 for x in parts))
    if k < 2 or not np.isfinite(ms_w) or ms_w == 0:
        return float("nan"), float("nan"), k - 1, n - k, ms_w
    f = (ss_b / (k - 1)) / ms_w
    return float(f), float(stats.f.sf(f, k - 1, n - k)), k - 1, n - k, ms_w


def split_plot_anova(df: pd.DataFrame, metrics: Sequence[str], a: str = "controller",
                     b: str = "M", subject: str = "replicate") -> pd.DataFrame:
    """Split-plot ANOVA: factor ``a`` (two levels) within a scenario, ``b`` between.

    A scenario is a (``b``, ``subject``) pair that both levels of ``a`` ran (an incomplete
    pair is left out). With two levels the within-scenario part is exactly a one-way ANOVA
    of the paired differences ``d = y_A - y_B`` over ``b`` (its F is the interaction's;
    the controller's F is ``N mean(d)^2 / MS_within(d)``), the between part a one-way ANOVA
    of the scenario means over ``b``. Exact for balanced designs (the campaign's); with
    unequal group sizes the controller effect uses the weighted mean difference.

    Returns
    -------
    DataFrame
        ``metric, effect (a, b, a:b), F, df_num, df_den, p`` (NaN where a cell is constant).

    Raises
    ------
    ValueError
        When ``a`` has not exactly two levels.
    """
    import pandas as pd
    from scipy import stats

    lv = levels(df[a])
    if len(lv) != 2:
        raise ValueError(f"{a}: the split-plot ANOVA here takes exactly two levels, got {lv}")
    rows = []
    for m in metrics:
        w = df.pivot_table(index=[b, subject], columns=a, values=m, observed=True).dropna()
        if w.empty or lv[0] not in w.columns or lv[1] not in w.columns:
            continue
        g = w.index.get_level_values(b).to_numpy()
        d = (w[lv[0]] - w[lv[1]]).to_numpy(float)
        s = (0.5 * (w[lv[0]] + w[lv[1]])).to_numpy(float)
        f_int, p_int, df1, df2, ms_d = _one_way(d, g)
        f_b, p_b, _, _, _ = _one_way(s, g)
        if np.isfinite(ms_d) and ms_d > 0:
            f_a = len(d) * float(d.mean()) ** 2 / ms_d
            p_a = float(stats.f.sf(f_a, 1, df2))
        else:
            f_a = p_a = float("nan")
        rows += [{"metric": m, "effect": a, "F": f_a, "df_num": 1, "df_den": df2, "p": p_a},
                 {"metric": m, "effect": b, "F": f_b, "df_num": df1, "df_den": df2, "p": p_b},
                 {"metric": m, "effect": f"{a}:{b}", "F": f_int, "df_num": df1, "df_den": df2,
                  "p": p_int}]
    return pd.DataFrame(rows, columns=["metric", "effect", "F", "df_num", "df_den", "p"])


def corrected_effects(effects: pd.DataFrame, method: str = "bonferroni",
                      alpha: float = 0.05) -> pd.DataFrame:
    """The simple main effects with ``p_adj``: ``method`` applied within each metric's
    family (the family :func:`heatmon.campaign.stats.simple_main_effects` corrects with
    Holm), any ``statsmodels.stats.multitest.multipletests`` method."""
    from statsmodels.stats.multitest import multipletests

    out = effects.reset_index(drop=True)  # a concatenation may repeat index labels
    out["p_adj"] = np.nan
    for idx in out.groupby("metric").groups.values():
        p = out.loc[idx, "p"].to_numpy(float)
        ok = np.isfinite(p)
        adj = np.full(len(p), np.nan)
        if ok.any():
            adj[ok] = multipletests(p[ok], alpha=alpha, method=method)[1]
        out.loc[idx, "p_adj"] = adj
    out["correction"] = method
    return out


def tukey_effects(df: pd.DataFrame, metrics: Sequence[str], a: str = "controller",
                  b: str = "M") -> pd.DataFrame:
    """Controllers within each ``b`` level and ``b`` levels within each controller, by
    Tukey's HSD over all the (``a``, ``b``) cells of one metric (independent groups).

    Returns the columns of :func:`heatmon.campaign.stats.simple_main_effects` the claims
    read (``metric, level, compare, A, B, mean_A, mean_B, p_adj``) with ``test`` "Tukey HSD".
    """
    import itertools

    import pandas as pd
    from statsmodels.stats.multicomp import pairwise_tukeyhsd

    rows = []
    la, lb = levels(df[a]), levels(df[b])
    for m in metrics:
        x = df[[a, b, m]].dropna()
        if x.empty:
            continue
        cell = (x[a].astype(str) + "|" + x[b].astype(str)).to_numpy()
        res = pairwise_tukeyhsd(x[m].to_numpy(float), cell)
        names = [str(n) for n in res.groupsunique]
        p_of = {frozenset((names[i], names[j])): float(p) for (i, j), p in
                zip(itertools.combinations(range(len(names)), 2), res.pvalues)}
        means = x.groupby(cell)[m].mean()
        wanted = [(vb, a, u, v, f"{u}|{vb}", f"{v}|{vb}")
                  for vb in lb for u, v in itertools.combinations(la, 2)]
        wanted += [(va, b, u, v, f"{va}|{u}", f"{va}|{v}")
                   for va in la for u, v in itertools.combinations(lb, 2)]
        rows += [{"metric": m, "level": level, "compare": comp, "A": u, "B": v,
                  "mean_A": float(means[cu]), "mean_B": float(means[cv]),
                  "p_adj": p_of[frozenset((cu, cv))], "test": "Tukey HSD"}
                 for level, comp, u, v, cu, cv in wanted if cu in names and cv in names]
    return pd.DataFrame(rows, columns=["metric", "level", "compare", "A", "B", "mean_A",
                                       "mean_B", "p_adj", "test"])
