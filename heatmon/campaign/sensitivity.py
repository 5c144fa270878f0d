"""Each claim's verdict under the paper's analysis and under the alternatives a reader may
prefer: which verdicts depend on the method.

The paper's analysis is the two-way ANOVA on independent runs with pairwise comparisons
(the claims table, :func:`heatmon.campaign.claims_table`, reads them Holm-corrected). The
alternatives change one part each:

* ``split-plot``: the interactions from the split-plot ANOVA (controller within scenario,
  :func:`heatmon.campaign.methods.split_plot_anova`), pairwise comparisons as the paper's;
* ``Bonferroni``: the pairwise comparisons Bonferroni-corrected (the same family);
* ``Tukey HSD``: the pairwise comparisons by Tukey's HSD over the six cells (independent
  groups; the controllers' pairing is not used).

A verdict *depends on the method* when the four columns do not all agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from .claims import claims_table
from .methods import corrected_effects, split_plot_anova, tukey_effects

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["METHODS", "method_sensitivity"]

#: The columns of the sensitivity table, the paper's first.
METHODS = ("two-way + Holm (paper)", "split-plot + Holm", "two-way + Bonferroni",
           "two-way + Tukey HSD")


def _verdict(h: object) -> str:
    return "n/a" if h is None else ("holds" if h else "fails")


def method_sensitivity(df: pd.DataFrame, anova: pd.DataFrame, effects: pd.DataFrame,
                       ks: pd.DataFrame | None, metrics: Sequence[str], alpha: float = 0.05,
                       nmpc: str | None = None, ptf: str | None = None) -> pd.DataFrame:
    """The claims table's verdicts under each of :data:`METHODS`.

    Parameters are those of :func:`heatmon.campaign.claims_table` (``df`` of the two
    compared controllers only, ``effects`` Holm-corrected) and the metrics analysed.

    Returns
    -------
    DataFrame
        ``id, claim``, one column per method (``holds`` / ``fails`` / ``n/a``) and
        ``depends`` (``yes`` when the methods disagree). Empty when the claims table is.
    """
    import pandas as pd

    base = claims_table(df, anova, effects, ks, alpha=alpha, nmpc=nmpc, ptf=ptf)
    if base.empty:
        return pd.DataFrame(columns=["id", "claim", *METHODS, "depends"])
    pair_on = "replicate" in df.columns and df["controller"].nunique() == 2
    split = (split_plot_anova(df, metrics) if pair_on else None)
    tables = {
        METHODS[0]: base,
        METHODS[1]: (claims_table(df, split, effects, ks, alpha=alpha, nmpc=nmpc, ptf=ptf)
                     if split is not None else None),
        METHODS[2]: claims_table(df, anova, corrected_effects(effects, "bonferroni", alpha),
                                 ks, alpha=alpha, nmpc=nmpc, ptf=ptf, p_column="p_adj",
                                 method="Bonferroni"),
        METHODS[3]: claims_table(df, anova, tukey_effects(df, metrics), ks, alpha=alpha,
                                 nmpc=nmpc, ptf=ptf, p_column="p_adj", method="Tukey"),
    }
    out = base[["id", "claim"]].copy()
    for name, t in tables.items():
        got = dict(zip(t["id"], t["holds"])) if t is not None else {}
        out[name] = [_verdict(got.get(i)) for i in out["id"]]
    out["depends"] = ["yes" if len(set(r)) > 1 else "no"
                      for r in out[list(METHODS)].itertuples(index=False)]
    return out.reset_index(drop=True)
