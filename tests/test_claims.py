"""The claims table of Sec. VII and of the abstract on synthetic results frames."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import heatmon.campaign as cp
from heatmon.campaign.claims import (
    CLAIM_COLUMNS,
    PAPER_INTERACTIONS,
    claims_summary,
    claims_table,
    lines_cross,
)

# cell means (NMPC, PTF) per M of a synthetic campaign, chosen so that some claims hold
# and others do not:
MEANS = {
    # V: similar at M = 5 (the NMPC just below: the lines do not cross), PTF rising with M,
    # NMPC flat -> every V claim holds but the NMPC's own change with M
    "V": {"nmpc": (0.49, 0.50, 0.50), "ptf": (0.50, 0.62, 0.74)},
    # A: the NMPC is the rougher one -> "smoother" does not hold
    "A": {"nmpc": (1.00, 1.00, 1.00), "ptf": (0.50, 0.50, 0.50)},
    # T_f: PTF worse at every M -> "differs at M = 5" holds, "the same at 7, 9" does not
    "T_f": {"nmpc": (20.0, 20.0, 20.0), "ptf": (40.0, 40.0, 40.0)},
    # T_n: only M matters -> both T_n pairwise claims hold
    "T_n": {"nmpc": (0.10, 0.08, 0.06), "ptf": (0.10, 0.08, 0.06)},
    # T_o: equal at M = 5, NMPC lower at 7 and 9
    "T_o": {"nmpc": (0.25, 0.17, 0.13), "ptf": (0.25, 0.27, 0.20)},
}
SD = {"V": 0.02, "A": 0.05, "T_f": 2.0, "T_n": 0.005, "T_o": 0.01}


def frame(seed: int = 0, n: int = 30, means: dict | None = None,
          names: tuple[str, str] = ("nmpc", "ptf")) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    means = means or MEANS
    recs = []
    for ctrl, name in zip(("nmpc", "ptf"), names):
        for mi, m in enumerate((5, 7, 9)):
            for r in range(n):
                recs.append({"controller": name, "policy": ctrl, "M": m, "replicate": r,
                             **{k: means[k][ctrl][mi] + SD[k] * rng.standard_normal()
                                for k in means}})
    return pd.DataFrame(recs)


def table(df: pd.DataFrame, **kw) -> pd.DataFrame:
    metrics = [m for m in cp.METRICS if m in df.columns]
    anova = cp.anova_table(df, metrics)
    effects = pd.concat([cp.simple_main_effects(df, m) for m in metrics], ignore_index=True)
    ks = cp.ks_per_cell(df, metrics)
    return claims_table(df, anova, effects, ks, **kw).set_index("id")


def test_a_claim_that_holds_and_one_that_does_not():
    t = table(frame())
    assert list(t.reset_index().columns) == list(CLAIM_COLUMNS)
    # holds: V similar at M = 5, NMPC lower at 7 and 9, PTF's V rising notably with M
    assert t.loc["V.ctrl_M5", "holds"] is True
    assert t.loc["V.ctrl_large_M", "holds"] is True
    assert t.loc["V.M_ptf", "holds"] is True
    assert t.loc["V.interaction", "holds"] is True
    assert t.loc["V.shape", "holds"] is True  # ordinal, the greater change for PTF
    assert t.loc["V.interaction", "paper"] == "F = 43.03, p < 0.01"
    assert t.loc["V.interaction", "campaign"].startswith("F = ")
    # does not hold: the synthetic NMPC is the rougher one
    assert t.loc["A.smoother", "holds"] is False
    assert "NMPC 1" in t.loc["A.smoother", "campaign"]
    # T_f: differs at M = 5 (holds) but not "the same" at 7 and 9 (does not)
    assert t.loc["T_f.ctrl_M5", "holds"] is True
    assert t.loc["T_f.ctrl_large_M", "holds"] is False
    # T_n depends on M only: both claims hold
    assert t.loc["T_n.ctrl", "holds"] is True and t.loc["T_n.M", "holds"] is True
    # T_o: equal at M = 5, NMPC lower beyond
    assert t.loc["T_o.ctrl_M5", "holds"] is True
    assert t.loc["T_o.ctrl_large_M", "holds"] is True
    # abstract: outperforms on T_f and T_o, not on T_n (never better) -> overall not
    assert t.loc["abstract.outperforms.T_f", "holds"] is True
    assert t.loc["abstract.outperforms.T_n", "holds"] is False
    assert t.loc["abstract.outperforms", "holds"] is False
    assert t.loc["abstract.lower_V", "holds"] is True
    assert t.loc["ks", "holds"] in (True, False)
    # a claim the earlier table lacked: the PTF's T_f flat while its V rises (holds)
    assert t.loc["T_f.no_rise_ptf", "holds"] is True
    line = claims_summary(t.reset_index())
    assert "do not" in line and "A.smoother" in line and "T_f.ctrl_large_M" in line


def test_lines_cross_on_synthetic_gaps():
    assert lines_cross([-20.0, -5.0, 10.0])  # the sides swap between levels
    assert lines_cross([3.0, -1.0, 2.0])
    assert not lines_cross([-20.0, -18.5, -9.8])  # opposite trends, no crossing
    assert not lines_cross([-2.0, 0.0, -1.0])  # touching is not crossing
    assert not lines_cross([0.0, 0.0, 0.0])


def test_interaction_shapes_and_bounds():
    # T_f: the lines cross between M = 7 and 9 (disordinal), strong enough for p < 0.01
    means = {**MEANS, "T_f": {"nmpc": (20.0, 25.0, 30.0), "ptf": (40.0, 30.0, 20.0)}}
    t = table(frame(1, means=means))
    assert t.loc["T_f.interaction", "holds"] is True
    assert t.loc["T_f.shape", "holds"] is True
    assert "(lines cross: disordinal)" in t.loc["T_f.shape", "campaign"]
    # opposite trends but the NMPC lower at every M: the lines do not cross, so the
    # interaction is ordinal and the paper's "disordinal" does not hold
    apart = {**MEANS, "T_f": {"nmpc": (20.0, 22.0, 24.0), "ptf": (40.0, 35.0, 30.0)}}
    ta = table(frame(1, means=apart))
    assert ta.loc["T_f.interaction", "holds"] is True
    assert ta.loc["T_f.shape", "holds"] is False
    assert "(no crossing: ordinal)" in ta.loc["T_f.shape", "campaign"]
    # T_n's interaction bound is the printed p = 0.01, as the others': a p of about 0.03
    # does not meet it (the earlier reading took 0.05)
    assert PAPER_INTERACTIONS["T_n"][2] == 0.01
    assert all(b == 0.01 for _, _, b, _ in PAPER_INTERACTIONS.values())
    # no interaction at all in T_f: the interaction claim fails, the shape one too
    flat = {**MEANS, "T_f": {"nmpc": (20.0, 20.0, 20.0), "ptf": (20.0, 20.0, 20.0)}}
    t2 = table(frame(5, means=flat))
    assert t2.loc["T_f.interaction", "holds"] is False
    # PTF's V flat in M: the "rises notably" claim fails, V similar everywhere
    vflat = {**MEANS, "V": {"nmpc": (0.5, 0.5, 0.5), "ptf": (0.5, 0.5, 0.5)}}
    t3 = table(frame(3, means=vflat))
    assert t3.loc["V.M_ptf", "holds"] is False
    assert t3.loc["V.M_nmpc", "holds"] is False  # the NMPC's V flat in M too
    vup = {**MEANS, "V": {"nmpc": (0.40, 0.50, 0.60), "ptf": (0.50, 0.62, 0.74)}}
    assert table(frame(3, means=vup)).loc["V.M_nmpc", "holds"] is True
    assert t3.loc["V.ctrl_large_M", "holds"] is False
    assert t3.loc["abstract.lower_V", "holds"] is False


def test_levels_found_by_policy_and_missing_metric_undecided():
    df = frame(4, names=("nmpc_kv2", "ptf_v06")).drop(columns=["A"])
    t = table(df)
    assert t.loc["V.ctrl_large_M", "holds"] is True  # nmpc_kv2 / ptf_v06 found by policy
    assert t.loc["A.smoother", "holds"] is None  # no smoothness column: undecided
    assert "cannot be decided" in claims_summary(t.reset_index())
    # no PTF level: an empty table
    only = df[df["policy"] == "nmpc"]
    empty = claims_table(only, pd.DataFrame(), pd.DataFrame())
    assert empty.empty and list(empty.columns) == list(CLAIM_COLUMNS)
    assert claims_summary(empty).startswith("Claims: no NMPC / PTF")


@pytest.mark.parametrize("seed", [10, 11])
def test_claims_table_is_deterministic(seed):
    a = table(frame(seed))
    b = table(frame(seed))
    pd.testing.assert_frame_equal(a, b)


def test_one_replicate_leaves_the_findings_undecided_as_the_claims():
    """One replicate per cell: no paired test, p_holm NaN; the findings table says
    undecided (None, n/a in the report), as the claims table does, never 'holds'."""
    df = frame(n=1)
    effects = pd.concat([cp.simple_main_effects(df, m) for m in ("V", "T_o")],
                        ignore_index=True)
    ctrl = effects[effects["compare"] == "controller"]
    assert ctrl["p_holm"].isna().all()
    find = cp.paper_findings(df, effects)
    assert len(find) == 6 and find["holds"].map(lambda h: h is None).all()
    from heatmon.campaign.report import _fmt

    assert {r[-1] for r in _fmt(find)} == {"n/a"}


def test_v_explains_tf_reads_the_slope_within_m():
    """T_f ~ V + C(M) over the PTF runs: a faster run with a smaller T_f holds, T_f
    independent of V does not."""
    df = frame(6)
    rng = np.random.default_rng(6)
    ptf = df["controller"] == "ptf"
    df.loc[ptf, "V"] = 0.5 + 0.05 * rng.standard_normal(int(ptf.sum()))
    df.loc[ptf, "T_f"] = 60.0 - 40.0 * df.loc[ptf, "V"] + rng.standard_normal(int(ptf.sum()))
    t = table(df)
    assert t.loc["T_f.V_explains", "holds"] is True
    assert "slope -" in t.loc["T_f.V_explains", "campaign"]
    df.loc[ptf, "T_f"] = 40.0 + 2.0 * rng.standard_normal(int(ptf.sum()))
    assert table(df).loc["T_f.V_explains", "holds"] is False


def test_lilliefors_beside_ks_rejects_what_ks_with_estimated_parameters_passes():
    """A skewed cell: the paper's KS (estimated mean and deviation) passes it, Lilliefors'
    test (the right null for estimated parameters) does not; both rows in the table."""
    df = frame(7)
    rng = np.random.default_rng(7)
    cell = (df["controller"] == "ptf") & (df["M"] == 9)
    df.loc[cell, "T_f"] = 30.0 + 5.0 * rng.exponential(size=int(cell.sum()))
    ks = cp.ks_per_cell(df, ["T_f"]).set_index(["controller", "M"])
    assert ks.loc[("ptf", 9), "p"] > 0.05 > ks.loc[("ptf", 9), "p_lilliefors"]
    t = table(df)
    assert t.loc["normality.lilliefors", "holds"] is False
    assert "ptf/M=9/T_f" in t.loc["normality.lilliefors", "campaign"]
