"""``uavcosim run``: build one system, fly it, write its results folder.

The system comes either from a system file (TOML/JSON) or an SSP, or from a scenario and
a controller (the standard closed loop). ``--param`` overrides are applied on top; the
run writes its time series (``timeseries.parquet`` or ``timeseries.csv``, the variables and
interval of :mod:`..recording`), ``summary.json`` and (unless disabled) the figures.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..engine.inprocess import DEFAULT_ENGINE, in_process_engine
from ..engine.master import RunResult, simulate
from ..engine.observers import DEFAULT_FORMAT
from ..engine.watchdog import DEFAULT_STEP_TIMEOUT, SignalStop
from ..errors import UavCosimError
from ..preflight import check_system
from ..provenance import utc_now
from ..recording import plan_recording
from ..registry import DEFAULT_CONTROLLER
from ..results import RESULTS_ROOT, write_summary
from ..system import DEFAULT_ALGORITHM, DEFAULT_STEP, System, load_system
from ..uav.tracks import DEFAULT_TRACK
from ..uav.verdict import TrackingRules
from .controllers import controller_variables, prepare_loop, resolve_controller
from .folders import ResultsFolder, check_out, new_run_path

StepProgress = Callable[[int, int], None]


@dataclass
class RunRequest:
    """What ``uavcosim run`` was asked for (``None``: the default or the file's value).

    Attributes
    ----------
    fmu_dir : pathlib.Path
        Where the project's FMUs are built.
    system_file : pathlib.Path, optional
        A system file or SSP (``.ssp``/``.ssd`` or an unpacked folder); excludes
        ``scenario`` and ``controller``.
    scenario : str, optional
        Built-in scenario name or scenario file [``paper``].
    controller : str, optional
        Controller key or user FMU path [the registry's default controller].
    step, stop_time : float, optional
        Communication step and stop time [s].
    algorithm : str, optional
        Master algorithm.
    engine : str
        ``fmi`` (the FMUs through fmpy) or ``in-process`` (their components imported from
        the FMU archives, :mod:`..engine.inprocess`) [fmi].
    track : str, optional
        ``paper`` or ``realistic`` [paper]; only with a scenario and a controller.
    params : sequence of (str, str, object)
        ``(instance, parameter, value)`` overrides.
    out : pathlib.Path, optional
        Results folder [a new folder under ``results/``]; written as ``<out>.partial`` and
        renamed when the run ends (:mod:`.folders`).
    overwrite : bool
        Replace an existing non-empty ``out`` (once the new result is complete).
    record : sequence of str, optional
        Variables or globs to record (``--record``; each may be a comma-separated list;
        ``all``); None: the default of :mod:`..recording`.
    output_interval : float, optional
        [s] between two rows of the time series, a whole number of steps; None: every
        step.
    record_every : int, optional
        Deprecated: one row every N steps (``output_interval = N * step``); excludes
        ``output_interval``.
    timeseries_format : str
        ``parquet`` (units in the schema) or ``csv`` (units in ``columns.json``).
    plots : bool
        Draw the PNG figures.
    step_timeout : float, optional
        Wall time [s] one tick may take (the watchdog); None: no watchdog.
    tracking : TrackingRules, optional
        Thresholds of the tracking verdict [the defaults of :mod:`..uav.verdict`].
    command : list of str, optional
        The command line, for the summary's provenance [``sys.argv``].
    """

    fmu_dir: Path
    system_file: Path | None = None
    scenario: str | None = None
    controller: str | None = None
    step: float | None = None
    stop_time: float | None = None
    algorithm: str | None = None
    engine: str = DEFAULT_ENGINE
    track: str | None = None
    params: Sequence[tuple[str, str, Any]] = field(default_factory=list)
    out: Path | None = None
    overwrite: bool = False
    record: Sequence[str] | None = None
    output_interval: float | None = None
    record_every: int | None = None
    timeseries_format: str = DEFAULT_FORMAT
    plots: bool = True
    step_timeout: float | None = DEFAULT_STEP_TIMEOUT
    tracking: TrackingRules | None = None
    command: list[str] | None = None


@dataclass(frozen=True)
class RunReport:
    """A finished run: the master's result, the written summary and the folder."""

    result: RunResult
    summary: dict[str, Any]
    out_dir: Path

    @property
    def exit_status(self) -> int:
        """0 completed or crashed, 1 a unit failed, ``128 + signal`` interrupted."""
        o = self.result.outcome
        if o.status == "interrupted":
            import signal

            name = o.details.get("signal", "SIGINT")
            return 128 + int(getattr(signal, name, signal.SIGINT))
        return 1 if o.status == "error" else 0


def _overrides(req: RunRequest) -> dict[str, Any]:
    given = {"step": req.step, "stop_time": req.stop_time, "algorithm": req.algorithm}
    return {k: v for k, v in given.items() if v is not None}


def _file_system(path: Path, overrides: dict[str, Any]) -> System:
    """The system of a system file or an SSP."""
    if path.suffix.lower() in (".ssp", ".ssd") or path.is_dir():
        from ..ssp import read_ssp

        if not path.exists():
            raise UavCosimError(f"{path}: file not found")
        return read_ssp(path, overrides=overrides)
    return load_system(path, overrides)


def _standard_system(
    req: RunRequest, overrides: dict[str, Any], note: Callable[[str], None] | None
) -> tuple[System, str]:
    """The standard closed loop of ``req.scenario`` and ``req.controller``, and its label."""
    from ..scenario import get_scenario, standard_system

    scenario = get_scenario(req.scenario or "paper")
    ctrl_path, ctrl_model = resolve_controller(req.controller or DEFAULT_CONTROLLER, req.fmu_dir)
    track = req.track or DEFAULT_TRACK
    prepare_loop([(ctrl_path, ctrl_model)], req.fmu_dir, "--controller", progress=note, track=track)
    system = standard_system(
        ctrl_path,
        req.fmu_dir,
        scenario,
        step=overrides.get("step", DEFAULT_STEP),
        stop_time=overrides.get("stop_time"),
        algorithm=overrides.get("algorithm", DEFAULT_ALGORITHM),
        track=track,
        controller_variables=controller_variables(ctrl_path, ctrl_model),
    )
    label = f"{scenario.name}-{ctrl_path.stem}"
    return system, label if track == DEFAULT_TRACK else f"{label}-{track}"


def build_system(req: RunRequest, note: Callable[[str], None] | None = None) -> tuple[System, str]:
    """The system ``req`` describes, with its ``--param`` overrides, and a run label.

    Parameters
    ----------
    req : RunRequest
        The request.
    note : callable, optional
        Receives progress lines (FMUs being built).

    Returns
    -------
    (System, str)
        The system and the label of a new results folder.

    Raises
    ------
    UavCosimError
        Conflicting options, unknown names, unreadable files, an unknown instance in a
        parameter override.
    """
    overrides = _overrides(req)
    if req.system_file is not None:
        if req.controller or req.scenario or req.track:
            raise UavCosimError(
                "--system describes the whole system: do not combine it with "
                "--controller, --scenario or --track"
            )
        system = _file_system(req.system_file, overrides)
        label = system.name
    else:
        system, label = _standard_system(req, overrides, note)
    for inst, name, value in req.params:
        if inst not in system.instances:
            raise UavCosimError(
                f"--param {inst}.{name}: unknown instance {inst!r}; known: "
                f"{', '.join(system.instances)}"
            )
        system.instances[inst].parameters[name] = value
    return system, label


def _source(req: RunRequest) -> Path | None:
    """The file the system came from: the system file or SSP, or a scenario file."""
    if req.system_file is not None:
        return req.system_file
    if req.scenario is not None and Path(req.scenario).is_file():
        return Path(req.scenario)
    return None


def _controller_file(req: RunRequest) -> Path | None:
    """The controller file (``--controller FILE.py``) the controller FMU is built from."""
    c = req.controller
    if c and c.lower().endswith(".py") and Path(c).is_file():
        return Path(c)
    return None


def run(
    req: RunRequest,
    start: Callable[[System, Path], StepProgress | None] | None = None,
    note: Callable[[str], None] | None = None,
) -> RunReport:
    """Build the system, make the results folder, simulate and write the summary.

    Parameters
    ----------
    req : RunRequest
        The request.
    start : callable, optional
        Called with the system and the results folder just before the simulation; may
        return a step-progress callback ``(k, n)`` for the master.
    note : callable, optional
        Receives progress lines (FMUs being built).

    Returns
    -------
    RunReport
        The result, the summary (as written to ``summary.json``) and the folder. A
        crash is an outcome in the summary, not an error.
    """
    system, label = build_system(req, note)
    # parameters against the FMUs, runnable binaries, memory, what to record: exit 2
    # before any folder (every step is kept in memory for the metrics)
    check_system(system)
    if req.engine == "in-process":
        system = in_process_engine(system)
    recording = plan_recording(
        system, req.record, req.output_interval, req.record_every, req.timeseries_format
    )
    out = req.out if req.out is not None else new_run_path(RESULTS_ROOT, label)
    check_out(out, req.overwrite)
    with ResultsFolder(out, req.overwrite) as folder, SignalStop() as stop:
        progress = start(system, out) if start is not None else None
        started = utc_now()
        result = simulate(
            system,
            output=recording.output(folder.path),
            progress=progress,
            observers=[stop],
            step_timeout=req.step_timeout,
        )
        try:
            summary = write_summary(
                result,
                system,
                folder.path,
                plots=req.plots,
                rules=req.tracking,
                command=req.command,
                started=started,
                source=_source(req),
                controller_file=_controller_file(req),
                extra={"engine": req.engine},
            )
        finally:  # what was computed is kept, even if the summary could not be written
            folder.commit()
    return RunReport(result, summary, out)
