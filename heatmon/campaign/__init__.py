"""The Sec. VII statistical campaign: design, execution, results store and analysis.

A campaign is a balanced two-factor design: controller (NMPC, PTF, optionally a learned
policy) x number of POIs M (5, 7, 9), with R replicates per cell. Scenarios are *paired*:
replicate r of level M uses the seed ``paired_seed(base_seed, M, r)`` for every controller,
so all controllers meet the same POIs, the same xi_0 and the same start (SPEC decision 10).

Modules, one job each:

* :mod:`~heatmon.campaign.design` -- :class:`CampaignDesign` and :class:`ControllerSpec`,
  strict pydantic models of ``configs/campaign.yaml``; :func:`load_design`;
  :func:`check_hooks` (from :mod:`~heatmon.campaign.trust`).
* :mod:`~heatmon.campaign.trust` -- the trust boundaries: the allow-list of ``simulate`` /
  ``metrics`` hooks (:func:`check_hooks`) and the safe names of runs and files.
* :mod:`~heatmon.campaign.controllers` -- the controller levels checked at load: policy,
  spec argument, ``kwargs`` (one team built per spec), no ``trust`` from a file.
* :mod:`~heatmon.campaign.tasks` -- the typed records: :class:`CampaignTask` (one run, what
  :func:`build_tasks` makes) and :class:`RunResult` (its result row); :func:`paired_seed`.
* :mod:`~heatmon.campaign.one` -- :func:`run_one` (a pure function of its task that
  never raises for a failed run); :mod:`~heatmon.campaign.batched` -- :func:`run_batch`, a
  group of runs as the copies of one batched env; :mod:`~heatmon.campaign.values` -- the
  result columns of a finished run;
* :mod:`~heatmon.campaign.runner` -- :func:`prepare_out`, :func:`run_campaign`.
* :mod:`~heatmon.campaign.executors` -- one interface (``submit`` / ``as_completed``) over
  the calling process, local worker processes and a dask.distributed cluster.
* :mod:`~heatmon.campaign.store` -- :class:`ResultStore` (SQLite ``DIR/results.sqlite``,
  one transaction per row; an empty or damaged file is refused, never started over) and
  :func:`load_results`.
* :mod:`~heatmon.campaign.lock` -- :class:`FolderLock`: one campaign at a time per output
  folder (an OS lock on ``DIR/.lock``).
* :mod:`~heatmon.campaign.stats` -- KS per cell, two-way ANOVA, simple main effects, the
  paper's findings: pure functions of a DataFrame.
* :mod:`~heatmon.campaign.claims` -- :func:`claims_table`: every claim of Sec. VII and of
  the abstract beside the campaign's figure, holds or not.
* :mod:`~heatmon.campaign.figures` -- Fig. 10 box plots and Fig. 11 interaction plots.
* :mod:`~heatmon.campaign.report` -- :func:`analyze`: ``report.md``, ``report.html``.

CLI: ``heatmon campaign`` and ``heatmon analyze DIR`` (:mod:`heatmon.cli.campaign`).
"""

from __future__ import annotations

from ._common import METRICS, CampaignError, inside
from .claims import claims_summary, claims_table
from .design import (
    DEFAULT_HOOKS,
    CampaignDesign,
    ControllerSpec,
    Design,
    check_hooks,
    find_config,
    load_design,
)
from .executors import DaskExecutor, Executor, InlineExecutor, ProcessExecutor, make_executor
from .lock import FolderLock
from .report import analyze
from .runner import CampaignSummary, prepare_out, run_campaign, run_one
from .stats import (
    anova_table,
    describe_cells,
    ks_per_cell,
    paper_findings,
    simple_main_effects,
    two_way_anova,
)
from .store import COLUMNS, ResultStore, load_results, read_design_doc
from .tasks import SAFETY_KINDS, CampaignTask, RunResult, build_tasks, paired_seed, run_id

__all__ = [
    "COLUMNS",
    "DEFAULT_HOOKS",
    "METRICS",
    "SAFETY_KINDS",
    "CampaignDesign",
    "CampaignError",
    "CampaignSummary",
    "CampaignTask",
    "ControllerSpec",
    "DaskExecutor",
    "Design",
    "Executor",
    "FolderLock",
    "InlineExecutor",
    "ProcessExecutor",
    "ResultStore",
    "RunResult",
    "analyze",
    "anova_table",
    "build_tasks",
    "check_hooks",
    "claims_summary",
    "claims_table",
    "describe_cells",
    "find_config",
    "inside",
    "ks_per_cell",
    "load_design",
    "load_results",
    "make_executor",
    "paired_seed",
    "paper_findings",
    "prepare_out",
    "read_design_doc",
    "run_campaign",
    "run_id",
    "run_one",
    "simple_main_effects",
    "two_way_anova",
]
