"""One run (:func:`run_one`), the output folder (:func:`prepare_out`) and the campaign loop
(:func:`run_campaign`)."""

from __future__ import annotations

import datetime as _dt
import json
import logging
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TypedDict

from heatmon_env.atomic import write_text

from ._common import FORMAT_VERSION, CampaignError, inside, json_default
from .batched import group_tasks, run_batch
from .design import CampaignDesign, check_hooks
from .executors import Executor, make_executor
from .lock import FolderLock
from .one import run_one
from .report import analyze
from .store import ResultStore, read_design_doc
from .tasks import CampaignTask, RunResult, build_tasks

__all__ = ["CampaignSummary", "prepare_out", "run_campaign", "run_one"]

log = logging.getLogger(__name__)

#: Runs of one controller and M run together as the copies of one batched env, at most this
#: many (:mod:`heatmon.campaign.batched`): the Sec. VII design's 30 replicates of a cell in
#: one env (per period the Python of the policy and the env is paid once for all copies).
DEFAULT_BATCH = 30


def prepare_out(out: str | Path, design: CampaignDesign, tasks: list[CampaignTask],
                force: bool = False) -> Path:
    """Create ``out`` and write ``design.json``; refuse a different design unless ``force``.

    :func:`run_campaign` calls it holding the folder's :class:`~heatmon.campaign.FolderLock`.

    Raises
    ------
    CampaignError
        When ``out/design.json`` holds another design (the message names the fields that
        differ) or is unreadable, and ``force`` is false.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "design.json"
    new = design.as_dict()
    fp = design.fingerprint()
    if path.exists():
        try:
            old = read_design_doc(out)
        except CampaignError:
            if not force:
                raise
            old = {}
        if old.get("fingerprint") != fp and not force:
            od = old.get("design", {})
            diff = sorted(k for k in set(od) | set(new) if od.get(k) != new.get(k))
            raise CampaignError(
                f"{out} holds results of a different campaign design (changed: "
                f"{', '.join(diff) or 'format'}). Use another --out folder, or --force to adopt"
                " the new design (finished runs whose task is unchanged are kept, the others"
                " rerun).")
    doc = {
        "format": FORMAT_VERSION,
        "fingerprint": fp,
        "design": new,
        "source": design.source,
        "written_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "tasks": [[t.run_id, t.task_hash] for t in tasks],
    }
    write_text(path, json.dumps(doc, indent=1, default=json_default))
    return out


class CampaignSummary(TypedDict):
    """What :func:`run_campaign` returns."""

    total: int  # runs of the design
    skipped: int  # already finished with the same task hash
    done: int  # stored by this call (errored ones included)
    errors: int  # stored with an error (retried by the next call)
    lost: int  # never stored: the worker died or the task was cancelled
    violations: int  # runs stored by this call that left the safe set
    wall_time: float  # seconds of this call
    runs_per_minute: float
    out: str
    complete: bool  # no errors and nothing lost


def run_campaign(
    design: CampaignDesign,
    out: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    dask_local: int | None = None,
    executor: Executor | None = None,
    force: bool = False,
    keep_trajectories: bool = False,
    progress: bool = True,
    analyze_at_end: bool = True,
    allowed_hooks: Iterable[str] = (),
    stop: Callable[[], bool] | None = None,
    batch: int = DEFAULT_BATCH,
) -> CampaignSummary:
    """Run (or resume) a campaign into ``out``.

    The campaign holds the folder's lock (:class:`~heatmon.campaign.FolderLock` on
    ``out/.lock``) from start to end, so a second campaign into the same folder is
    refused at once; the lock is released however the call ends (Ctrl-C included).

    Parameters
    ----------
    design : CampaignDesign
    out : str or Path
        Output folder: ``design.json``, ``results.sqlite``, ``trajectories/``, the report.
    workers, scheduler, dask_local
        Executor choice (see :func:`heatmon.campaign.make_executor`), unless ``executor``
        is given.
    force : bool
        Adopt a changed design in an existing folder.
    keep_trajectories : bool
        Write each run's trajectory to ``out/trajectories/RUN_ID.npz``.
    progress : bool
        tqdm progress bar with ETA.
    analyze_at_end : bool
        Write the report when every run is finished.
    allowed_hooks : iterable of str
        Modules (or ``module:function``) the design's ``simulate`` / ``metrics`` may name
        besides the defaults (:func:`heatmon.campaign.check_hooks`; the CLI's
        ``--allow-hook``).
    stop : callable, optional
        Asked after each result is stored; when it returns True the campaign stops as on
        Ctrl-C (KeyboardInterrupt). The CLI passes its Ctrl-C flag: a KeyboardInterrupt
        raised inside a native solver may be swallowed, a flag is not.
    batch : int
        Runs of one controller and M run together, at most this many, as the copies of
        one batched env (:mod:`heatmon.campaign.batched`; the same rows as one by one);
        1 runs every run by itself. A group is one task of the executor: a killed
        campaign loses the groups in flight.

    Raises
    ------
    CampaignError
        A hook not allowed, another campaign holding the folder, a different design in
        it, an unreadable store: before any run starts. A store that fails mid-campaign
        (disk full): the rows stored before are kept.
    KeyboardInterrupt
        Ctrl-C: the finished runs are stored, the rerun resumes.
    """
    check_hooks(design, allowed_hooks)  # before anything is imported or written
    out = Path(out)
    with FolderLock(out):
        return _run_locked(design, out, workers=workers, scheduler=scheduler,
                           dask_local=dask_local, executor=executor, force=force,
                           keep_trajectories=keep_trajectories, progress=progress,
                           analyze_at_end=analyze_at_end, stop=stop, batch=batch)


def _store_row(store: ResultStore, row: RunResult | None, counts: dict[str, int]) -> None:
    """Store one finished run (None: lost) and count it; warn of a run that left the safe set."""
    if row is None:
        return
    store.append(row)
    counts["done"] += 1
    counts["errors"] += int(row.error is not None)
    if row.safety_violations:
        counts["unsafe"] += 1
        if counts["unsafe"] <= 5:
            log.warning("run %s left the safe set: %d violations", row.run_id,
                        row.safety_violations)


def _run_locked(design: CampaignDesign, out: Path, *, workers: int, scheduler: str | None,
                dask_local: int | None, executor: Executor | None, force: bool,
                keep_trajectories: bool, progress: bool, analyze_at_end: bool,
                stop: Callable[[], bool] | None, batch: int) -> CampaignSummary:
    """:func:`run_campaign` inside the folder's lock."""
    # trajectories are written by the workers: an absolute path means the same folder
    # whatever their working directory (on a cluster: the same shared filesystem path)
    tasks = build_tasks(design, out.resolve() if keep_trajectories else out,
                        keep_trajectories)
    for t in tasks:  # defence in depth: every file a worker writes stays inside out
        if t.trajectory_path:
            inside(out, t.trajectory_path, "trajectory file")
    db = out / "results.sqlite"
    # an existing store is checked before anything is written into the folder
    store = ResultStore(db, create=True) if db.exists() else None
    try:
        out = prepare_out(out, design, tasks, force=force)
        store = store or ResultStore(db, create=True)
    except BaseException:
        if store is not None:
            store.close()
        raise
    finished = store.finished()
    todo = [t for t in tasks if finished.get(t.run_id) != t.task_hash]
    skipped = len(tasks) - len(todo)
    lost = 0
    counts = {"done": 0, "errors": 0, "unsafe": 0}
    t0 = time.perf_counter()
    own = executor is None
    ex: Executor | None = executor
    bar = None
    futures: dict = {}
    try:
        if ex is None:
            ex = make_executor(workers, scheduler, dask_local)
        if progress and todo:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(tasks), initial=skipped, desc=f"campaign {design.name}",
                       unit="run", smoothing=0.05, dynamic_ncols=True)
        # every task is queued at once; each result is stored the moment it arrives, so a
        # killed campaign loses only the runs in flight (queued ones were never started)
        for group in group_tasks(todo, batch):
            if len(group) == 1:
                futures[ex.submit(run_one, group[0])] = group
            else:
                futures[ex.submit(run_batch, group)] = group
        for fut in ex.as_completed(list(futures)):
            group = futures[fut]
            try:
                got = fut.result()
                rows: list[RunResult | None] = got if isinstance(got, list) else [got]
            except Exception as err:  # noqa: BLE001 - worker died / task lost: not stored
                lost += len(group)
                if lost <= 5:
                    log.warning("run %s lost (%s: %s); rerun to retry it",
                                ", ".join(t.run_id for t in group), type(err).__name__, err)
                rows = [None] * len(group)
            for row in rows:
                _store_row(store, row, counts)
            if bar is not None:
                bar.update(len(group))
                bar.set_postfix(errors=counts["errors"], lost=lost, refresh=False)
            if stop is not None and stop():
                raise KeyboardInterrupt
    except BaseException as err:
        if isinstance(err, KeyboardInterrupt):
            log.warning("campaign interrupted: finished runs are stored; rerun to resume")
        if own and ex is not None:  # the runs in flight would not be stored: not waited for
            ex.abort(futures)
            ex = None
        elif ex is not None:
            ex.cancel(futures)
        raise
    finally:
        if bar is not None:
            bar.close()
        if own and ex is not None:
            ex.close()
        store.close()
    wall = time.perf_counter() - t0
    done, errors, unsafe = counts["done"], counts["errors"], counts["unsafe"]
    summary = CampaignSummary(
        total=len(tasks), skipped=skipped, done=done, errors=errors, lost=lost,
        violations=unsafe,
        wall_time=wall, runs_per_minute=60.0 * done / wall if wall > 0 and done else 0.0,
        out=str(out), complete=errors == 0 and lost == 0)
    if analyze_at_end and summary["complete"]:
        analyze(out)
    return summary
