"""``run_campaign``: a spec's cases flown by every controller on Dask, into one folder.

The campaign folder ``OUT`` holds ``campaign.json`` (the resolved spec, the FMU hashes, the
versions), ``cases/<id>.toml`` (one scenario file per case), ``cases.parquet`` (one row per
case and controller), ``journal/`` while it runs, ``timeseries/`` with
``keep_timeseries``, and ``logs/`` when a local worker printed anything.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ..build import DEFAULT_FMU_DIR
from ..engine.inprocess import archive_component
from ..registry import LOOP_MODELS, MODELS, SENSOR_MODEL
from ..util import to_jsonable
from .cases import Case, make_cases, rerun_template, write_cases
from .defaults import CAMPAIGN_FILE, CASES_DIR, DEFAULT_RECYCLE_AFTER, LOGS_DIR
from .errors import CampaignError
from .progress import CampaignProgress
from .spec import CampaignSpec, load_spec
from .store import ResultStore, controller_slug
from .worker import CaseTask, FmuFile, FmuShipment

Note = Callable[[str], None]


@dataclass(frozen=True)
class CampaignResult:
    """A finished (or interrupted) campaign.

    Attributes
    ----------
    out : pathlib.Path
        The campaign folder.
    table : pandas.DataFrame
        ``cases.parquet``: one row per finished (case, controller).
    spec : CampaignSpec
    spec_info : dict
        What the report shows of the spec, and ``rerun``: case id -> command template.
    ran, skipped : int
        Runs flown now, and runs already finished before (``resume``).
    wall_time : float
        [s] of this call.
    """

    out: Path
    table: pd.DataFrame
    spec: CampaignSpec
    spec_info: dict[str, Any]
    ran: int
    skipped: int
    wall_time: float


def _silent(_: str) -> None:
    pass


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _shipment(
    spec: CampaignSpec, fmu_dir: Path, note: Note
) -> tuple[dict[str, FmuFile], tuple[str, ...], dict[str, tuple[str, str | None]]]:
    """Build what is missing, check user FMUs; the files to ship, the loop's keys and
    controller label -> (shipment key, project model or None)."""
    from ..app.controllers import prepare_loop, resolve_controller
    from ..uav.tracks import get_track

    resolved = [resolve_controller(c, fmu_dir) for c in spec.controllers]
    prepare_loop(resolved, fmu_dir, "campaign:", progress=note, track=spec.track)
    loop = list(LOOP_MODELS) + ([SENSOR_MODEL] if get_track(spec.track).sensor else [])
    files: dict[str, FmuFile] = {}
    for m in loop:
        path = Path(fmu_dir) / MODELS[m].fmu_file
        data = path.read_bytes()
        files[m] = FmuFile(path.name, _sha(data), data)
    controllers: dict[str, tuple[str, str | None]] = {}
    for label, (path, model) in zip(spec.controllers, resolved):
        if spec.engine == "in-process":  # a foreign FMU: one line before any flight
            archive_component(path, f"{spec.source}: controller {label!r} ({path})")
        data = Path(path).read_bytes()
        key = model or f"user-{_sha(data)[:16]}"
        files[key] = FmuFile(Path(path).name, _sha(data), data)
        controllers[label] = (key, model)
    return files, tuple(loop), controllers


def _dimensions_text(spec: CampaignSpec) -> str:
    return "; ".join(f"{k} = {json.dumps(d.to_dict())}" for k, d in spec.dimensions.items())


def spec_info(spec: CampaignSpec, out: Path, cases: list[Case]) -> dict[str, Any]:
    """What ``write_report`` shows of the campaign, and the re-run command templates."""
    return {
        "name": spec.name,
        "description": spec.description,
        "track": spec.track,
        "scenario": spec.base_scenario,
        "replace_faults": spec.replace_faults,
        "step": spec.step,
        "stop_time": spec.stop_time,
        "algorithm": spec.algorithm,
        "N": spec.n,
        "seed": spec.seed,
        "controllers": list(spec.controllers),
        "sampler": spec.sampler,
        "dimensions": _dimensions_text(spec),
        "out": str(out),
        "rerun": {c.case_id: rerun_template(spec, out, c.case_id) for c in cases},
    }


def _check_empty(out: Path, resume: bool) -> bool:
    """Refuse a non-empty folder without ``resume``; whether there is a campaign to resume."""
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out}: exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return False
    if not resume:
        raise CampaignError(f"--out {out}: the folder is not empty; use --resume to continue it")
    return True


def _check_resume(out: Path, spec: CampaignSpec, fmus: dict[str, str]) -> None:
    """Refuse to resume another campaign, or this one with other FMUs."""
    meta = out / CAMPAIGN_FILE
    if not meta.is_file():
        raise CampaignError(f"--out {out}: not a campaign folder (no {CAMPAIGN_FILE})")
    try:
        before = json.loads(meta.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CampaignError(f"{meta}: unreadable: {e}") from None
    now = to_jsonable(spec.cases_key())
    was = before.get("cases", {})
    differ = sorted(k for k in set(now) | set(was) if now.get(k) != was.get(k))
    if differ:
        raise CampaignError(
            f"--resume {out}: the spec differs from the one that started it in "
            f"{', '.join(differ)}; resume with the same spec or choose another --out"
        )
    old = before.get("fmu_sha256", {})
    changed = sorted(k for k in fmus if k in old and old[k] != fmus[k])
    if changed:
        raise CampaignError(
            f"--resume {out}: the FMUs changed since the campaign started "
            f"({', '.join(changed)}); resume with the same build or choose another --out"
        )


def _write_meta(out: Path, spec: CampaignSpec, fmus: dict[str, str]) -> None:
    from ..results import versions

    meta = out / CAMPAIGN_FILE
    runs = []
    if meta.is_file():
        runs = json.loads(meta.read_text(encoding="utf-8")).get("runs", [])
    runs.append(
        {"started": _dt.datetime.now().isoformat(timespec="seconds"), "engine": spec.engine}
    )
    data = {
        "spec": spec.to_dict(),
        "cases": spec.cases_key(),
        "fmu_sha256": fmus,
        "versions": versions(),
        "runs": runs,
    }
    meta.write_text(json.dumps(to_jsonable(data), indent=2) + "\n", encoding="utf-8")


def _tasks(
    spec: CampaignSpec,
    cases: list[Case],
    controllers: Mapping[str, tuple[str, str | None]],
    done: set[tuple[str, str]],
    token: str,
    keep_timeseries: bool,
) -> list[CaseTask]:
    every = max(1, round(spec.timeseries_interval / spec.step)) if keep_timeseries else 0
    tasks = []
    for case in cases:
        columns = {
            **case.columns(),
            "step": spec.step,
            "track": spec.track,
            "stop_time": spec.stop_time,
            "algorithm": spec.algorithm,
            "scenario_file": f"{CASES_DIR}/{case.case_id}.toml",
        }
        for label, (key, model) in controllers.items():
            if (case.case_id, label) in done:
                continue
            tasks.append(
                CaseTask(
                    key=f"uavcosim-{token}-{case.case_id}-{controller_slug(label)}",
                    case_id=case.case_id,
                    controller=label,
                    fmu=key,
                    model=model,
                    scenario=case.text,
                    columns=columns,
                    track=spec.track,
                    algorithm=spec.algorithm,
                    step=spec.step,
                    stop_time=spec.stop_time,
                    timeseries_every=every,
                    step_timeout=spec.step_timeout,
                    engine=spec.engine,
                )
            )
    return tasks


def run_campaign(
    spec: CampaignSpec | str | Path,
    out: Path | str,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    keep_timeseries: bool = False,
    progress: bool = True,
    fmu_dir: Path | str = DEFAULT_FMU_DIR,
    recycle_after: int | None = DEFAULT_RECYCLE_AFTER,
    note: Note | None = None,
) -> CampaignResult:
    """Fly every case of ``spec`` with every controller; write the campaign folder ``out``.

    Parameters
    ----------
    spec : CampaignSpec, str or pathlib.Path
        A loaded spec, a built-in spec name or a spec file.
    out : path-like
        The campaign folder; it must be empty or absent unless ``resume``.
    workers : int, optional
        Worker processes of the LocalCluster [CPU count, at most one per run].
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); excludes ``workers``.
    resume : bool
        Continue the campaign in ``out``: runs already there are not flown again.
    keep_timeseries : bool
        Also keep each run's time series (every ``timeseries_interval`` s) as Parquet.
    progress : bool
        Show the progress bar on stderr.
    fmu_dir : path-like
        Where the project's FMUs are built (missing or stale ones are built first).
    recycle_after : int, optional
        Replace a worker process after this many cases (``None``: never).
    note : callable, optional
        Receives one-line messages (FMUs built, cluster, dashboard).

    Returns
    -------
    CampaignResult

    Raises
    ------
    CampaignSpecError, CampaignError, UavCosimError
        A bad spec, a non-empty ``out`` without ``resume``, a resume of another campaign,
        an unreachable scheduler, a failed build or a controller off the port contract.
    """
    t0 = time.perf_counter()
    note = note or _silent
    if workers is not None and scheduler is not None:
        raise CampaignError("--workers and --scheduler exclude each other")
    spec = spec if isinstance(spec, CampaignSpec) else load_spec(spec)
    out = Path(out)
    resuming = _check_empty(out, resume)
    cases = make_cases(spec)
    files, loop, controllers = _shipment(spec, Path(fmu_dir), note)
    hashes = {m: files[m].sha256 for m in loop}
    hashes.update({label: files[key].sha256 for label, (key, _) in controllers.items()})
    if resuming:
        _check_resume(out, spec, hashes)
    out.mkdir(parents=True, exist_ok=True)
    _write_meta(out, spec, hashes)
    write_cases(cases, out)
    store = ResultStore(out)
    if resuming:  # what a killed master left in the journal joins the table first
        store.consolidate(order=list(spec.controllers))
    done = store.finished()
    token = uuid.uuid4().hex[:12]
    tasks = _tasks(spec, cases, controllers, done, token, keep_timeseries)
    total = len(cases) * len(controllers)
    note(
        f"campaign {spec.name}: {len(cases)} cases x {len(controllers)} controllers = "
        f"{total} runs, {total - len(tasks)} already finished, {len(tasks)} to fly"
    )
    try:
        if tasks:
            shipment = FmuShipment(token, files, loop, recycle_after, None)
            _fly(tasks, shipment, store, out, workers, scheduler, progress, total, note)
    finally:
        table = store.consolidate(order=list(spec.controllers))
    info = spec_info(spec, out, cases)
    wall = time.perf_counter() - t0
    return CampaignResult(out, table, spec, info, len(tasks), total - len(tasks), wall)


def _fly(
    tasks: list[CaseTask],
    shipment: FmuShipment,
    store: ResultStore,
    out: Path,
    workers: int | None,
    scheduler: str | None,
    progress: bool,
    total: int,
    note: Note,
) -> None:
    """Run the tasks on a cluster, each finished row stored at once."""
    from ..app.fanout import worker_count
    from .engine import cluster_client, dashboard_link, run_tasks, ship, unship

    scratch = Path(tempfile.mkdtemp(prefix="uavcosim-campaign-"))
    logs = out / LOGS_DIR
    bar = None
    try:
        n = worker_count(len(tasks), workers)
        if not scheduler:
            logs.mkdir(exist_ok=True)
            shipment.log_dir = str(logs.resolve())
        with cluster_client(n, scheduler, scratch) as client:
            where = scheduler or f"a LocalCluster of {n} single-threaded worker processes"
            note(f"engine: dask.distributed on {where}")
            link = dashboard_link(client)
            note(f"dashboard: {link}" if link else "dashboard: none (install bokeh to get one)")
            ship(client, shipment)
            bar = CampaignProgress(total, total - len(tasks), enabled=progress)

            def on_row(row: dict[str, Any], ts: bytes | None) -> None:
                store.append(row, ts)
                bar.finished(row["outcome"])

            try:
                run_tasks(client, tasks, shipment.name, on_row, bar)
            finally:
                if scheduler:
                    unship(client, shipment)
    finally:
        if bar is not None:
            bar.close()
        shutil.rmtree(scratch, ignore_errors=True)
        if logs.is_dir():
            for f in logs.iterdir():
                if f.stat().st_size == 0:
                    f.unlink()
            if not any(logs.iterdir()):
                logs.rmdir()
