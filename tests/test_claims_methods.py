"""The other analyses of a campaign (split-plot ANOVA, Bonferroni, Tukey's HSD) and the
sensitivity of the claims' verdicts to them, on synthetic results frames."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from test_claims import frame, table

import heatmon.campaign as cp
from heatmon.campaign.methods import corrected_effects, split_plot_anova, tukey_effects
from heatmon.campaign.sensitivity import METHODS, method_sensitivity


def _blocked(seed: int = 0, n: int = 20, block_sd: float = 5.0) -> pd.DataFrame:
    """T_o with a large per-scenario offset shared by both controllers (the pairing) and a
    small interaction: the two-way ANOVA drowns it in the scenario scatter, the split-plot
    ANOVA removes that scatter."""
    rng = np.random.default_rng(seed)
    recs = []
    for m, gap in ((5, 0.0), (7, 0.3), (9, 0.6)):
        for r in range(n):
            block = block_sd * rng.standard_normal()
            for ctrl, shift in (("nmpc", 0.0), ("ptf", gap)):
                recs.append({"controller": ctrl, "policy": ctrl, "M": m, "replicate": r,
                             "T_o": 10.0 + block + shift + 0.3 * rng.standard_normal()})
    return pd.DataFrame(recs)


def test_split_plot_matches_the_ols_with_scenario_blocks():
    """The interaction F equals the within-scenario test of an OLS with one dummy per
    scenario (the textbook split-plot), and it finds what the two-way ANOVA misses."""
    import statsmodels.api as sm
    from statsmodels.formula.api import ols

    df = _blocked()
    sp = split_plot_anova(df, ["T_o"]).set_index("effect")
    d = df.assign(s=df["M"].astype(str) + "_" + df["replicate"].astype(str),
                  c=df["controller"], m=df["M"].astype(str))
    with warnings.catch_warnings():  # the scenario dummies span M: rank-deficient by design
        warnings.simplefilter("ignore")
        full = ols("T_o ~ C(s) + C(c) + C(c):C(m)", data=d).fit()
    red = ols("T_o ~ C(s) + C(c)", data=d).fit()
    f_ols = sm.stats.anova_lm(red, full)["F"].iloc[1]
    assert sp.loc["controller:M", "F"] == pytest.approx(f_ols, rel=1e-9)
    assert sp.loc["controller:M", "df_num"] == 2 and sp.loc["controller:M", "df_den"] == 57
    assert sp.loc["controller:M", "p"] < 0.01
    two_way = cp.two_way_anova(df, "T_o")
    assert two_way.loc["controller:M", "p"] > 0.05
    with pytest.raises(ValueError, match="exactly two levels"):
        split_plot_anova(df.assign(controller="nmpc"), ["T_o"])


def test_bonferroni_and_tukey_are_at_least_holm_and_name_the_same_comparisons():
    df = frame(2)
    eff = pd.concat([cp.simple_main_effects(df, m) for m in ("V", "T_f")], ignore_index=True)
    bon = corrected_effects(eff, "bonferroni")
    assert (bon["p_adj"] >= bon["p_holm"] - 1e-15).all() and bon["p_adj"].le(1).all()
    # each metric is its own family, also when the concatenation repeats index labels
    repeated = pd.concat([cp.simple_main_effects(df, m) for m in ("V", "T_f")])
    assert np.allclose(corrected_effects(repeated, "bonferroni")["p_adj"], bon["p_adj"])
    v = eff[eff["metric"] == "V"]
    assert np.allclose(bon.loc[bon["metric"] == "V", "p_adj"],
                       np.minimum(1.0, v["p"] * len(v)))
    tk = tukey_effects(df, ["V", "T_f"])
    key = ["metric", "level", "compare", "A", "B"]
    merged = tk.merge(eff, on=key)
    assert len(merged) == len(eff) == 18 and tk["p_adj"].between(0, 1).all()
    assert np.allclose(merged["mean_A_x"], merged["mean_A_y"])


def test_the_sensitivity_table_flags_a_verdict_that_depends_on_the_method():
    df = _blocked()
    df["T_o"] = df["T_o"] / 10.0  # the T_o range of the paper's campaign
    for k in ("V", "T_f", "T_n"):  # the other metrics of the base frame
        df[k] = frame(0, n=20)[k].to_numpy()
    metrics = ["T_f", "T_n", "T_o", "V"]
    anova = cp.anova_table(df, metrics)
    eff = pd.concat([cp.simple_main_effects(df, m) for m in metrics], ignore_index=True)
    sens = method_sensitivity(df, anova, eff, cp.ks_per_cell(df, metrics), metrics)
    assert list(sens.columns) == ["id", "claim", *METHODS, "depends"]
    row = sens.set_index("id").loc["T_o.interaction"]
    assert row[METHODS[0]] == "fails" and row["split-plot + Holm"] == "holds"
    assert row["depends"] == "yes"
    same = sens[sens[list(METHODS)].nunique(axis=1) == 1]
    assert (same["depends"] == "no").all()
    base = table(df)
    assert dict(zip(sens["id"], sens[METHODS[0]])) == {
        i: ("n/a" if h is None else "holds" if h else "fails") for i, h in base["holds"].items()}

