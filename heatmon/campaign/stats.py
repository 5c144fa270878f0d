"""Statistics of a campaign's results: pure functions of a DataFrame with one row per run.

Cell descriptives, the one-sample Kolmogorov-Smirnov test per cell, the two-way ANOVA with
interaction, simple main effects with Holm's correction, and the Sec. VII claims checked.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ._common import METRICS

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "anova_table",
    "describe_cells",
    "ks_per_cell",
    "levels",
    "paper_findings",
    "simple_main_effects",
    "two_way_anova",
]


def describe_cells(df: pd.DataFrame, metrics: Sequence[str] = METRICS, a: str = "controller",
                   b: str = "M") -> pd.DataFrame:
    """Per (a, b) cell and metric: n, mean, std, median, 95 % CI of the mean."""
    import pandas as pd
    from scipy import stats

    rows = []
    for (la, lb), g in df.groupby([a, b], observed=True, sort=True):
        for m in metrics:
            x = g[m].dropna().to_numpy(float)
            n = len(x)
            mean = float(np.mean(x)) if n else np.nan
            sd = float(np.std(x, ddof=1)) if n > 1 else np.nan
            half = float(stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n)) if n > 1 else np.nan
            rows.append({a: la, b: lb, "metric": m, "n": n, "mean": mean, "std": sd,
                         "median": float(np.median(x)) if n else np.nan,
                         "ci_low": mean - half, "ci_high": mean + half})
    return pd.DataFrame(rows)


def ks_per_cell(df: pd.DataFrame, metrics: Sequence[str] = METRICS, a: str = "controller",
                b: str = "M") -> pd.DataFrame:
    """One-sample Kolmogorov-Smirnov test of normality per cell and metric, and Lilliefors'.

    The cell's data are standardised with its own mean and standard deviation and compared
    with N(0, 1) (``scipy.stats.kstest``), as in Sec. VII: ``D, p, normal`` (``p >= 0.05``).
    With estimated parameters that p is far too large (the test has little power);
    Lilliefors' test takes the same statistic with the null distribution for estimated
    parameters (``statsmodels.stats.diagnostic.lilliefors``): ``p_lilliefors`` and
    ``normal_lilliefors`` beside it.
    """
    import pandas as pd
    from scipy import stats
    from statsmodels.stats.diagnostic import lilliefors

    rows = []
    for (la, lb), g in df.groupby([a, b], observed=True, sort=True):
        for m in metrics:
            x = g[m].dropna().to_numpy(float)
            sd = np.std(x, ddof=1) if len(x) > 1 else 0.0
            d = p = p_l = np.nan
            if len(x) >= 3 and np.isfinite(sd) and sd > 0:
                res = stats.kstest((x - x.mean()) / sd, "norm")
                d, p = float(res.statistic), float(res.pvalue)
                if len(x) >= 4:  # Lilliefors' table starts at n = 4
                    p_l = float(lilliefors(x, dist="norm", pvalmethod="table")[1])
            rows.append({a: la, b: lb, "metric": m, "n": len(x), "D": d, "p": p,
                         "normal": bool(p >= 0.05) if np.isfinite(p) else None,
                         "p_lilliefors": p_l,
                         "normal_lilliefors": bool(p_l >= 0.05) if np.isfinite(p_l) else None})
    return pd.DataFrame(rows)


def two_way_anova(df: pd.DataFrame, metric: str, a: str = "controller",
                  b: str = "M") -> pd.DataFrame:
    """Two-way ANOVA with interaction of ``metric`` on factors ``a`` and ``b``.

    ``statsmodels`` OLS ``metric ~ C(a) * C(b)`` and ``anova_lm(typ=2)``. Returns a DataFrame
    indexed ``a, b, a:b, Residual`` with ``sum_sq, df, F, p``.
    """
    import pandas as pd
    import statsmodels.api as sm
    from statsmodels.formula.api import ols

    data = df[[metric, a, b]].dropna().copy()
    data[a] = data[a].astype(str)
    data[b] = data[b].astype(str)
    data = data.rename(columns={metric: "y", a: "fa", b: "fb"})
    model = ols("y ~ C(fa) * C(fb)", data=data).fit()
    tab = sm.stats.anova_lm(model, typ=2)
    tab = tab.rename(index={"C(fa)": a, "C(fb)": b, "C(fa):C(fb)": f"{a}:{b}"},
                     columns={"PR(>F)": "p"})
    return pd.DataFrame(tab[["sum_sq", "df", "F", "p"]])


def anova_table(df: pd.DataFrame, metrics: Sequence[str] = METRICS, a: str = "controller",
                b: str = "M") -> pd.DataFrame:
    """:func:`two_way_anova` of every metric in one long table (metric, effect, F, p...)."""
    import pandas as pd

    parts = []
    for m in metrics:
        t = two_way_anova(df, m, a, b).reset_index(names="effect")
        t.insert(0, "metric", m)
        parts.append(t)
    return pd.concat(parts, ignore_index=True)


def simple_main_effects(df: pd.DataFrame, metric: str, a: str = "controller", b: str = "M",
                        pair_on: str | None = "replicate",
                        alpha: float = 0.05) -> pd.DataFrame:
    """Pairwise comparisons within each level of the other factor, Holm-corrected.

    For every level of ``b``: every pair of ``a`` levels (paired t-test matched on
    ``pair_on`` when given and present, as the scenarios are paired; Welch otherwise). For
    every level of ``a``: every pair of ``b`` levels (Welch t-test, different scenarios).
    The p-values of one metric form one family, corrected with Holm's method
    (``statsmodels.stats.multitest.multipletests``).

    Returns
    -------
    DataFrame
        ``metric, within, level, compare, A, B, mean_A, mean_B, diff, t, p, p_holm,
        significant, test``.
    """
    import itertools

    import pandas as pd
    from scipy import stats
    from statsmodels.stats.multitest import multipletests

    rows = []

    def compare(g, factor, la, lb, paired):
        with warnings.catch_warnings():  # (near-)constant cells: scipy warns, p is NaN or 1
            warnings.simplefilter("ignore", RuntimeWarning)
            return _compare(g, factor, la, lb, paired)

    def _compare(g, factor, la, lb, paired):
        xa = g[g[factor] == la]
        xb = g[g[factor] == lb]
        if paired:
            m = xa[[pair_on, metric]].merge(xb[[pair_on, metric]], on=pair_on).dropna()
            x, y = m[f"{metric}_x"].to_numpy(float), m[f"{metric}_y"].to_numpy(float)
            res = stats.ttest_rel(x, y) if len(x) > 1 else None
            test = "paired t"
        else:
            x, y = xa[metric].dropna().to_numpy(float), xb[metric].dropna().to_numpy(float)
            res = stats.ttest_ind(x, y, equal_var=False) if min(len(x), len(y)) > 1 else None
            test = "Welch t"
        t_, p_ = (float(res.statistic), float(res.pvalue)) if res is not None else (np.nan,
                                                                                   np.nan)
        return {"A": la, "B": lb, "mean_A": float(np.mean(x)) if len(x) else np.nan,
                "mean_B": float(np.mean(y)) if len(y) else np.nan,
                "diff": (float(np.mean(x) - np.mean(y)) if len(x) and len(y) else np.nan),
                "t": t_, "p": p_, "test": test}

    paired = pair_on is not None and pair_on in df.columns
    levels_a = levels(df[a])
    levels_b = levels(df[b])
    for lb in levels_b:
        g = df[df[b] == lb]
        for x, y in itertools.combinations(levels_a, 2):
            rows.append({"metric": metric, "within": f"{b}={lb}", "level": lb, "compare": a,
                         **compare(g, a, x, y, paired)})
    for la in levels_a:
        g = df[df[a] == la]
        for x, y in itertools.combinations(levels_b, 2):
            rows.append({"metric": metric, "within": f"{a}={la}", "level": la, "compare": b,
                         **compare(g, b, x, y, False)})
    out = pd.DataFrame(rows)
    if len(out):
        p = out["p"].to_numpy(float)
        ok = np.isfinite(p)
        holm = np.full(len(p), np.nan)
        if ok.any():
            holm[ok] = multipletests(p[ok], alpha=alpha, method="holm")[1]
        out["p_holm"] = holm
        out["significant"] = out["p_holm"] < alpha
    return out


def levels(col: pd.Series) -> list:
    """The levels of a column present in the data (in category order when categorical)."""
    if hasattr(col, "cat"):
        return [c for c in col.cat.categories if (col == c).any()]
    return sorted(col.dropna().unique().tolist())


def paper_findings(df: pd.DataFrame, effects: pd.DataFrame, alpha: float = 0.05,
                   nmpc: str = "nmpc", ptf: str = "ptf") -> pd.DataFrame:
    """The Sec. VII claims checked on the data: lower V for the NMPC at M = 7 and 9, and
    T_o equal (no significant difference) or better (lower) for the NMPC.

    ``effects`` is the concatenated :func:`simple_main_effects` table. Returns a DataFrame
    ``claim, M, nmpc, ptf, p_holm, holds``; ``holds`` is None when ``p_holm`` is not a
    number (one replicate per cell: no test), as in the claims table.
    """
    import pandas as pd

    rows = []
    ctrls = set(map(str, df["controller"].unique()))
    if not {nmpc, ptf} <= ctrls:
        return pd.DataFrame(rows)
    for m in sorted(df["M"].unique()):
        for metric, claim in (("V", "V lower for NMPC"), ("T_o", "T_o equal or better for NMPC")):
            e = effects[(effects["metric"] == metric) & (effects["compare"] == "controller")
                        & (effects["level"] == m)]
            e = e[((e["A"] == nmpc) & (e["B"] == ptf)) | ((e["A"] == ptf) & (e["B"] == nmpc))]
            if e.empty:
                continue
            r = e.iloc[0]
            mn = r["mean_A"] if r["A"] == nmpc else r["mean_B"]
            mp = r["mean_B"] if r["A"] == nmpc else r["mean_A"]
            sig = bool(r["p_holm"] < alpha)
            undecided = not np.isfinite(r["p_holm"])
            if metric == "V":
                holds = sig and mn < mp
                if m == min(df["M"].unique()):
                    claim = "V similar at M=5 (PTF tuned)"
                    holds = not sig
            else:
                holds = (not sig) or mn < mp
            rows.append({"claim": claim, "M": int(m), "nmpc": mn, "ptf": mp,
                         "p_holm": float(r["p_holm"]),
                         "holds": None if undecided else bool(holds)})
    return pd.DataFrame(rows)

