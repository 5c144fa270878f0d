"""The campaign report: :func:`analyze` turns an output folder into tables, figures and
``report.md`` / ``report.html``."""

from __future__ import annotations

import base64
import html
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from heatmon_env.atomic import replacing, write_text

from ._common import METRICS, CampaignError
from .claims import claims_summary, claims_table, controller_names
from .figures import fig_boxplots, fig_interaction
from .methods import split_plot_anova
from .sensitivity import method_sensitivity
from .stats import (
    anova_table,
    describe_cells,
    ks_per_cell,
    paper_findings,
    simple_main_effects,
)
from .store import load_results, read_design_doc
from .tasks import SAFETY_KINDS

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["analyze"]

log = logging.getLogger(__name__)


def _fmt(df: pd.DataFrame, floatfmt: str = "{:.4g}") -> list[list[str]]:
    rows = []
    for _, r in df.iterrows():
        rows.append([floatfmt.format(v) if isinstance(v, (float, np.floating))
                     else "n/a" if v is None else str(v) for v in r.tolist()])  # None: undecided
    return rows


def _md_table(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(r) + " |" for r in _fmt(df)]
    return "\n".join(lines)


def _html_table(df: pd.DataFrame) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in df.columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in r) + "</tr>"
                   for r in _fmt(df))
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _safety_note(df: pd.DataFrame, design: dict[str, Any]) -> tuple[str, int]:
    """The report's line on the safe set, and the number of runs that left it."""
    measured = df[df["safety_violations"].notna()]
    if measured.empty:
        return (("Safe-set violations: not measured (the runs' simulator reports none, or the"
                " runs are of an earlier release)."), 0)
    bad = measured[measured["safety_violations"] > 0]
    kinds = ", ".join(
        f"{k} {int(measured[f'violations_{k}'].fillna(0).sum())}" for k in SAFETY_KINDS
        if measured[f"violations_{k}"].notna().any())
    closest = []
    d_safe = (design.get("scenario") or {}).get("safety_distance")
    for col, what in (("min_distance_collision", "closest approach of two robots"),
                      ("min_distance_boundary", "smallest clearance to the area's faces"),
                      ("min_distance_no_fly", "smallest clearance to a no-fly zone")):
        if measured[col].notna().any():
            extra = (f" (safety distance {d_safe} m)"
                     if col == "min_distance_collision" and d_safe is not None else "")
            closest.append(f"{what} {float(measured[col].min()):.3f} m{extra}")
    detail = (f"measured from the true distances: violations per kind {kinds or 'none'}"
              + ("; " + "; ".join(closest) if closest else ""))
    if bad.empty:
        return f"Runs with safe-set violations: 0 of {len(measured)} ({detail}).", 0
    ids = list(bad["run_id"])
    listed = ", ".join(ids[:20]) + (f" and {len(ids) - 20} more" if len(ids) > 20 else "")
    return ((f"Warning: runs with safe-set violations: {len(bad)} of {len(measured)},"
            f" {int(bad['safety_violations'].sum())} violations ({detail}). Runs: {listed}."),
            len(bad))


def _pair_tables(df: pd.DataFrame, metrics: list[str], alpha: float, nmpc: str | None,
                 ptf: str | None, anova: pd.DataFrame, effects: pd.DataFrame,
                 ks: pd.DataFrame) -> tuple[pd.DataFrame, ...]:
    """(runs, ANOVA, simple main effects, KS) of the NMPC and PTF levels alone; the full
    tables when those are the only levels (or one is missing)."""
    import pandas as pd

    ctrl = df["controller"].astype(str)
    if nmpc is None or ptf is None or set(ctrl.unique()) <= {nmpc, ptf}:
        return df, anova, effects, ks
    pair = df[ctrl.isin([nmpc, ptf])].copy()
    if hasattr(pair["controller"], "cat"):
        pair["controller"] = pair["controller"].cat.remove_unused_categories()
    enough = pair["M"].nunique() > 1 and len(pair) > pair.groupby(
        ["controller", "M"], observed=True).ngroups
    pair_anova = anova_table(pair, metrics) if enough else pd.DataFrame()
    pair_effects = pd.concat([simple_main_effects(pair, m, alpha=alpha) for m in metrics],
                             ignore_index=True)
    return pair, pair_anova, pair_effects, ks[ks["controller"].astype(str).isin([nmpc, ptf])]


def analyze(out: str | Path, alpha: float = 0.05, figures: bool = True) -> dict[str, Any]:
    """Statistics, figures and report of a campaign folder.

    Writes ``report.md``, ``report.html``, ``fig10_boxplots.png``, ``fig11_interaction.png``
    and the tables as CSV (``descriptives.csv``, ``ks.csv``, ``anova.csv``,
    ``simple_effects.csv``, ``findings.csv``, ``claims.csv``, ``split_plot_anova.csv``,
    ``sensitivity.csv``) into ``out``. The claims table
    (:func:`heatmon.campaign.claims_table`) sets every claim of Sec. VII and of the abstract
    beside this campaign's figure; the sensitivity table
    (:func:`heatmon.campaign.sensitivity.method_sensitivity`) gives each verdict under the
    split-plot ANOVA and the Bonferroni and Tukey corrections beside the paper's.

    The section "Safety" says how many runs left the safe set (violations measured from
    the true distances, per kind, and the closest approach), naming them; a run with
    violations stays in the statistics (it is reported, not hidden).

    Returns
    -------
    dict
        The tables as DataFrames (``descriptives, ks, anova, effects, findings, claims,
        split_plot_anova, sensitivity, solver``), ``claims_summary`` (one line),
        the paths ``report_md``, ``report_html`` and, with ``figures``, ``fig10``, ``fig11``;
        ``safety``, the safety line, and ``unsafe_runs``, the runs that left the safe set.

    Raises
    ------
    CampaignError
        When ``alpha`` is not in (0, 1) (NaN included), ``out`` holds no finished run, or
        its store or design file is missing or unreadable (one line saying what to do).
    """
    import pandas as pd

    if isinstance(alpha, bool) or not (isinstance(alpha, (int, float)) and 0 < alpha < 1):
        raise CampaignError(f"alpha: must be a significance level in (0, 1), got {alpha!r}")
    out = Path(out)
    df = load_results(out)
    allrows = load_results(out, include_errors=True)
    doc = read_design_doc(out)
    n_design = len(doc.get("tasks", [])) or len(allrows)
    if df.empty:
        raise CampaignError(f"{out}: no finished runs to analyse")
    # metrics a store of an earlier release lacks (A: NULL) are left out of the statistics
    metrics = [m for m in METRICS if m in df.columns and df[m].notna().any()]
    desc = describe_cells(df, metrics)
    ks = ks_per_cell(df, metrics)
    n_levels_ok = df["controller"].nunique() > 1 and df["M"].nunique() > 1
    anova = anova_table(df, metrics) if n_levels_ok and len(df) > df.groupby(
        ["controller", "M"], observed=True).ngroups else pd.DataFrame()
    effects = pd.concat([simple_main_effects(df, m, alpha=alpha) for m in metrics],
                        ignore_index=True)
    n_name, p_name = controller_names(df)  # nmpc / ptf, or the first of each policy
    # the paper's claims compare the NMPC with the PTF: with further levels (a learned
    # policy) they are checked on those two levels' runs alone (their own ANOVA and Holm
    # family), so adding a level does not change them
    pair_df, pair_anova, pair_effects, pair_ks = _pair_tables(
        df, metrics, alpha, n_name, p_name, anova, effects, ks)
    findings = paper_findings(pair_df, pair_effects, alpha=alpha, nmpc=n_name or "nmpc",
                              ptf=p_name or "ptf")
    claims = claims_table(pair_df, pair_anova, pair_effects, pair_ks, alpha=alpha,
                          nmpc=n_name, ptf=p_name)
    claims_line = claims_summary(claims)
    sensitivity = method_sensitivity(pair_df, pair_anova, pair_effects, pair_ks, metrics,
                                     alpha=alpha, nmpc=n_name, ptf=p_name)
    split = (split_plot_anova(pair_df, metrics) if len(claims) and "replicate" in pair_df
             and pair_df["controller"].nunique() == 2 else pd.DataFrame())
    solver = df.groupby(["controller", "M"], observed=True).agg(
        runs=("run_id", "count"), solve_ms_mean=("solve_time_mean", lambda s: 1e3 * s.mean()),
        solve_ms_median=("solve_time_median", lambda s: 1e3 * s.median()),
        solve_ms_max=("solve_time_max", lambda s: 1e3 * s.max()),
        solver_failures=("solver_failures", "sum"),
        safety_interventions=("safety_interventions", "sum"),
        qp_failures=("qp_failures", "sum"),
        runs_with_violations=("safety_violations", lambda s: int((s > 0).sum())),
        safety_violations=("safety_violations", "sum"),
        closest_robots_m=("min_distance_collision", "min"),
        wall_s_mean=("wall_time", "mean"),
    ).reset_index()
    for name, t in (("descriptives", desc), ("ks", ks), ("anova", anova),
                    ("simple_effects", effects), ("findings", findings), ("claims", claims),
                    ("split_plot_anova", split), ("sensitivity", sensitivity),
                    ("solver", solver)):
        with replacing(out / f"{name}.csv") as tmp:
            t.to_csv(tmp, index=False)
    figs = {}
    if figures:
        figs = {"fig10": out / "fig10_boxplots.png", "fig11": out / "fig11_interaction.png"}
        fig_boxplots(df, figs["fig10"], metrics)
        fig_interaction(df, figs["fig11"], metrics)

    design = doc.get("design", {})
    n_err = int(allrows["error"].notna().sum())
    header = (f"Design `{design.get('name', '?')}` (fingerprint `{doc.get('fingerprint', '?')}`):"
              f" controllers {[c['name'] for c in design.get('controllers', [])]}, M"
              f" {design.get('M')}, {design.get('replicates')} paired replicates, T ="
              f" {design.get('duration')} s, base seed {design.get('base_seed')}, coverage"
              f" radius {design.get('radius')} m. Runs analysed: {len(df)} of {n_design}"
              f" ({n_err} errored, {n_design - len(allrows)} missing).")
    safety_note, n_unsafe = _safety_note(df, design)
    if n_unsafe:
        log.warning("campaign report: %d runs left the safe set (see report.md)", n_unsafe)
    ks_tested = ks[ks["normal"].notna()]  # a cell of fewer than 3 runs is not tested
    ks_fail = ks_tested[~ks_tested["normal"].astype(bool)]
    untested = len(ks) - len(ks_tested)
    ks_note = (f"{len(ks_tested) - len(ks_fail)} of {len(ks_tested)} cells pass the"
               f" one-sample KS test at {alpha}"
               + (f" ({untested} cells of fewer than 3 runs or constant not tested)"
                  if untested else "") + (": failing " + ", ".join(
                   f"{r.controller}/M={r.M}/{r.metric}" for r in ks_fail.itertuples())
                   if len(ks_fail) else "."))
    lt = ks[ks["normal_lilliefors"].notna()] if "normal_lilliefors" in ks else ks.iloc[:0]
    lf = lt[~lt["normal_lilliefors"].astype(bool)]
    ks_note += (f" Lilliefors' test (the same statistic with the null for estimated mean and"
                f" deviation; with estimated parameters the KS p is far too large):"
                f" {len(lt) - len(lf)} of {len(lt)} cells pass" + (": failing " + ", ".join(
                    f"{r.controller}/M={r.M}/{r.metric}" for r in lf.itertuples())
                    if len(lf) else ".")) if len(lt) else ""
    n_dep = int((sensitivity["depends"] == "yes").sum()) if len(sensitivity) else 0
    sens_note = (
        "Each claim's verdict under the paper's analysis (two-way ANOVA on independent runs,"
        " pairwise comparisons Holm-corrected) and with one part changed: the interactions"
        " from the split-plot ANOVA (controller within scenario), the pairwise comparisons"
        " Bonferroni-corrected, or by Tukey's HSD over the cells (heatmon.campaign.sensitivity)."
        f" Verdicts that depend on the method: {n_dep}"
        + (" (" + ", ".join(sensitivity.loc[sensitivity["depends"] == "yes", "id"]) + ")"
           if n_dep else "") + ".")
    others = sorted(set(map(str, df["controller"].unique())) - {n_name, p_name})
    pair_note = (f" Checked on the {n_name} and {p_name} runs alone (their own ANOVA and"
                 f" Holm family; the other levels, {', '.join(others)}, are in the tables"
                 " above)." if others and pair_df is not df else "")
    sections = [
        ("Design", header, None),
        ("Safety", safety_note, None),
        ("Cell descriptives", None, desc),
        ("Normality (Kolmogorov-Smirnov per cell, Lilliefors beside it)", ks_note, ks),
        ("Two-way ANOVA with interaction (type II)",
         "F and p of controller, M and their interaction per metric.", anova),
        ("Simple main effects (Holm-corrected per metric)",
         ("Controllers compared within each M (paired t-test on the shared scenarios), M"
          " levels within each controller (Welch t-test)."), effects),
        ("Sec. VII findings checked",
         ("Paper: NMPC lower V than PTF at M = 7 and 9, T_o equal or better; V similar at"
          " M = 5 by tuning." + pair_note), findings),
        ("Claims of the paper, side by side",
         (claims_line + pair_note + " Each statement of Sec. VII and of the abstract with"
          " the paper's figure and this campaign's (heatmon.campaign.claims: pairwise results"
          f" Holm-corrected, alpha = {alpha}; 'the same' is no significant difference; A is"
          " the smoothness, time-mean ||a_xy||)."), claims),
        ("Split-plot ANOVA (controller within scenario)",
         ("The two controllers run on the same scenarios: M tested between scenarios, the"
          " controller and the interaction against the scatter of the paired differences"
          " (heatmon.campaign.methods.split_plot_anova)." + pair_note), split),
        ("Method sensitivity of the claims", sens_note + pair_note, sensitivity),
        ("Solver and safety statistics", None, solver),
    ]
    md = [f"# Campaign report: {design.get('name', out.name)}", ""]
    html_parts = [f"<h1>Campaign report: {design.get('name', out.name)}</h1>"]
    for title, text, table in sections:
        md += [f"## {title}", ""]
        html_parts.append(f"<h2>{title}</h2>")
        if text:
            md += [text, ""]
            html_parts.append(f"<p>{html.escape(text)}</p>")
        if table is not None and len(table):
            md += [_md_table(table), ""]
            html_parts.append(_html_table(table))
        if title == "Cell descriptives" and figs:
            md += ["![Fig. 10 box plots](fig10_boxplots.png)", "",
                   "![Fig. 11 interaction plots](fig11_interaction.png)", ""]
            for key in ("fig10", "fig11"):
                b64 = base64.b64encode(figs[key].read_bytes()).decode()
                html_parts.append(f'<p><img alt="{key}" src="data:image/png;base64,{b64}"'
                                  ' style="max-width:100%"></p>')
    write_text(out / "report.md", "\n".join(md))
    style = ("body{font-family:sans-serif;max-width:1400px;margin:auto}table{border-collapse:"
             "collapse;font-size:12px;margin-bottom:1em}td,th{border:1px solid #ccc;padding:"
             "2px 6px;text-align:right}")
    write_text(
        out / "report.html",
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>heatmon campaign</title>"
        f"<style>{style}</style></head><body>{''.join(html_parts)}</body></html>")
    log.info("campaign report: %s", out / "report.md")
    return {"descriptives": desc, "ks": ks, "anova": anova, "effects": effects,
            "findings": findings, "claims": claims, "claims_summary": claims_line,
            "split_plot_anova": split, "sensitivity": sensitivity,
            "solver": solver, "safety": safety_note,
            "unsafe_runs": n_unsafe, "report_md": out / "report.md",
            "report_html": out / "report.html", **figs}
