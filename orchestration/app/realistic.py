"""``uavcosim reproduce realistic``: the realistic track's numbers, through the FMUs.

Flies the QANFTC, the PID and the SOSMC on ``paper-feasible`` at 1 ms and 10 ms, and on
the other built-in scenarios at 1 ms, all in the realistic track (real rotors with motor
lag, ground, sensor noise and bias, smooth references), then the QANFTC on paper-feasible
with other sensor-noise draws (``ROBUSTNESS_SEEDS``), in parallel processes, and writes
``report.md``, ``results.json``, the feasibility table and the paper-style figures.

Requirements (each reported with its measured figure, met or not):

* the flight completes (no crash; a touchdown faster than 1 m/s or tilted more than
  0.35 rad is a crash);
* the applied rotor thrust stays inside ``[0, F_max]`` at every step (the time the plant
  clipped a command is reported);
* mean ``|error|`` over the last second of each Table 3 segment, against the set-points
  and with the sensor noise on: < 0.1 m in x, y, z and < 0.05 rad in psi;
* back inside the 0.1 m band within 5 s after each event (against the shaped reference);
* every touchdown at or below 1 m/s.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..registry import CONTROLLERS, REALISTIC_LOOP_MODELS, get_model
from ..system import DEFAULT_STEP, System
from ..uav.outcome import OutcomeRules
from ..uav.tracks import F_MAX, REALISTIC, Track
from ..uav.verdict import EOS_POS, EOS_PSI
from ..uav.verdict import RECOVERY as RECOVERY_LIMIT
from .fanout import Finished, Job, fan_out

TOUCHDOWN_LIMIT = OutcomeRules().touchdown_speed_max  # [m/s]
SCENARIOS = ("paper-feasible", "nominal", "rotor-loss", "bias", "gust")
STEPS = (DEFAULT_STEP, 0.010)  # [s] paper-feasible is flown at both
ROBUSTNESS_SEEDS = {DEFAULT_STEP: (1, 2, 3), 0.010: tuple(range(1, 41))}
"""Other sensor-noise draws (sensor ``seed``) the QANFTC flies on paper-feasible, per step."""


@dataclass(frozen=True)
class Flight:
    """One realistic-track flight of the study."""

    controller: str  # registered controller model
    scenario: str
    step: float  # [s]
    figures: bool = False
    sensor_seed: int | None = None  # None: the track's own seed

    @property
    def label(self) -> str:
        seed = "" if self.sensor_seed is None else f"-seed{self.sensor_seed}"
        return f"{self.controller}-{self.scenario}-{self.step * 1000:g}ms{seed}"


def flights(quick: bool = False) -> list[Flight]:
    """The study: every controller on paper-feasible at both steps, then the others."""
    models = [CONTROLLERS[k] for k in ("qanftc", "pid", "sosmc")]
    out = [Flight(m, "paper-feasible", h, figures=h == DEFAULT_STEP) for h in STEPS for m in models]
    if not quick:
        out += [Flight(m, sc, DEFAULT_STEP) for sc in SCENARIOS[1:] for m in models]
        out += [
            Flight(models[0], "paper-feasible", h, sensor_seed=k)
            for h in STEPS
            for k in ROBUSTNESS_SEEDS[h]
        ]
    return out


def judge(summary: dict[str, Any], f_max: float = F_MAX) -> dict[str, Any]:
    """The requirement figures of one run's metrics and outcome (see the module doc)."""
    m = summary.get("metrics") or {}
    head = m.get("headline") or {}
    outcome = summary["outcome"]
    eos = [s for s in (m.get("end_of_segment") or {}).get("segments") or [] if not s.get("partial")]
    mean = {a: max((s["mean"][a] for s in eos), default=math.nan) for a in ("x", "y", "z", "psi")}
    recovery = {
        f"{e['time']:g}": e["recovery_time"] for e in (m.get("recovery") or {}).get("events", [])
    }
    tds = outcome.get("touchdowns") or []
    lo, hi = head.get("thrust_applied_min"), head.get("thrust_applied_max")
    checks = {
        "completed": outcome["status"] == "completed",
        "thrust_in_limits": lo is not None and hi is not None and lo >= 0.0 and hi <= f_max,
        "eos_mean": bool(eos) and all(mean[a] < EOS_POS for a in "xyz") and mean["psi"] < EOS_PSI,
        "recovery": all(v is not None and v <= RECOVERY_LIMIT for v in recovery.values()),
        "touchdown": all(td["speed"] <= TOUCHDOWN_LIMIT for td in tds),
    }
    return {
        "outcome": outcome,
        "eos_mean_worst": mean,
        "recovery": recovery,
        "thrust_applied": [lo, hi],
        "time_saturated": head.get("time_saturated"),
        "time_allocation_clipped": head.get("time_allocation_clipped"),
        "touchdowns": tds,
        "rmse": {
            a: ((m.get("tracking") or {}).get("overall") or {}).get(a, {}).get("rmse")
            for a in ("x", "y", "z", "psi")
        },
        "checks": checks,
        "all_met": all(checks.values()),
    }


def in_process_system(
    controller: str,
    scenario: Any,
    step: float,
    controller_parameters: dict[str, Any] | None = None,
    stop_time: float | None = None,
    track: Track = REALISTIC,
) -> System:
    """The loop of ``controller`` on ``scenario`` (a name, a file or a ``Scenario``) in
    ``track`` (the realistic one by default) with the pure components in-process (no FMU,
    no build): the same code the FMUs run."""
    from ..registry import INJECTOR_MODEL, PLANT_MODEL, REFERENCE_MODEL, SENSOR_MODEL
    from ..scenario import Scenario, get_scenario, standard_system

    sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    system = standard_system(
        Path(get_model(controller).fmu_file),
        Path("."),
        sc,
        step=step,
        stop_time=stop_time,
        track=track,
        controller_parameters=controller_parameters,
        name=f"{controller}-{sc.name}",
    )
    models = {
        "reference": REFERENCE_MODEL,
        "controller": controller,
        "injector": INJECTOR_MODEL,
        "plant": PLANT_MODEL,
        "sensor": SENSOR_MODEL,
    }
    for name, inst in system.instances.items():
        inst.component = get_model(models[name]).component_class()
        inst.fmu = None
    return system


def judge_in_process(
    controller: str,
    scenario: str = "paper-feasible",
    step: float = DEFAULT_STEP,
    controller_parameters: dict[str, Any] | None = None,
    stop_time: float | None = None,
    sensor_seed: int | None = None,
) -> dict[str, Any]:
    """Fly :func:`in_process_system` (with sensor seed ``sensor_seed``, None: the track's)
    and judge it against the requirements."""
    from ..engine.master import simulate
    from ..results import run_metrics

    system = in_process_system(controller, scenario, step, controller_parameters, stop_time)
    if sensor_seed is not None:
        system.instances["sensor"].parameters["seed"] = sensor_seed
    r = simulate(system)
    summary = {"outcome": r.outcome.to_dict(), "metrics": run_metrics(r.data, system)}
    return {"wall_time_s": r.wall_time, **judge(summary)}


def fly(flight: Flight, fmu_dir: str, out_dir: str) -> dict[str, Any]:
    """Fly ``flight`` in the realistic track; its judged figures (a fan-out job)."""
    from ..engine.master import simulate
    from ..results import write_summary
    from ..scenario import get_scenario, standard_system

    fmu = Path(fmu_dir)
    sc = get_scenario(flight.scenario)
    system = standard_system(
        fmu / get_model(flight.controller).fmu_file,
        fmu,
        sc,
        step=flight.step,
        track=REALISTIC,
        name=flight.label,
    )
    if flight.sensor_seed is not None:
        system.instances["sensor"].parameters["seed"] = flight.sensor_seed
    out = Path(out_dir) / flight.label
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    r = simulate(system)  # the study keeps summaries and figures, no time series
    wall = time.perf_counter() - t0
    summary = write_summary(r, system, out, plots=False)
    result = {
        "label": flight.label,
        "controller": flight.controller,
        "scenario": flight.scenario,
        "step": flight.step,
        "sensor_seed": flight.sensor_seed,
        "wall_time_s": wall,
        **judge(summary),
    }
    if flight.figures:
        every = max(1, int(round(0.01 / flight.step)))
        frame = out / "figure_data.pkl"
        r.data.iloc[::every].reset_index(drop=True).to_pickle(frame)
        result["frame"] = str(frame)
    return result


_TABLE_HEAD = (
    "| controller | scenario | step | outcome | applied thrust [N] | "
    "time clipped by the allocation / by the plant [s] | "
    "EoS mean x / y / z [m] / psi [rad] | recovery after event [s] | touchdown [m/s] | "
    "thrust ok | EoS ok | recovery ok | touchdown ok | all met |"
)


def cell(v: Any, nd: int = 3, verdicts: tuple[str, str] = ("yes", "**no**")) -> str:
    """A figure as text: ``-`` for None, ``verdicts`` (met, missed) for a bool, ``nd``
    decimals for a float."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return verdicts[0] if v else verdicts[1]
    if isinstance(v, float):
        return "inf" if not math.isfinite(v) else f"{v:.{nd}f}"
    return str(v)


def _row(r: dict[str, Any]) -> str:
    o, c, w = r["outcome"], r["checks"], r["eos_mean_worst"]
    status = (
        o["status"]
        if o["status"] == "completed"
        else (f"**{o['status']} at {o['time']:.2f} s**: {o['reason']}")
    )
    rec = " / ".join(f"{k}: {cell(v, 2)}" for k, v in r["recovery"].items()) or "-"
    td = ", ".join(f"{t['speed']:.2f}" for t in r["touchdowns"]) or "-"
    lo, hi = r["thrust_applied"]
    seed = "" if r.get("sensor_seed") is None else f" (sensor seed {r['sensor_seed']})"
    return (
        f"| {get_model(r['controller']).key} | {r['scenario']}{seed} | {r['step'] * 1000:g} ms | "
        f"{status} | {cell(lo, 2)} .. {cell(hi, 2)} | "
        f"{cell(r['time_allocation_clipped'], 2)} / {cell(r['time_saturated'], 2)} | "
        f"{cell(w['x'])} / {cell(w['y'])} / {cell(w['z'])} / {cell(w['psi'])} | "
        f"{rec} | {td} | {cell(c['thrust_in_limits'])} | {cell(c['eos_mean'])} | "
        f"{cell(c['recovery'])} | {cell(c['touchdown'])} | {cell(r['all_met'])} |"
    )


def robustness_table(draws: list[dict[str, Any]]) -> list[str]:
    """Per step, how many sensor-noise draws complete and meet every requirement, then one
    row per draw (markdown)."""
    lines = [
        "The same flight with other sensor seeds (the noise and bias draws of "
        "`components/sensor_fmu/sensor.py`); the track's own seed is in the table above.",
        "",
        "| controller | step | draws | completed | all requirements met | crashed (seed at time) "
        "| missed (seed: requirements) |",
        "|" + "---|" * 7,
    ]
    keys = dict.fromkeys((r["controller"], r["step"]) for r in draws)
    for ctrl, step in keys:
        rs = [r for r in draws if (r["controller"], r["step"]) == (ctrl, step)]
        crashed = ", ".join(
            f"{r['sensor_seed']} at {r['outcome']['time']:.1f} s"
            for r in rs
            if not r["checks"]["completed"]
        )
        missed = "; ".join(
            f"{r['sensor_seed']}: " + ", ".join(k for k, ok in r["checks"].items() if not ok)
            for r in rs
            if r["checks"]["completed"] and not r["all_met"]
        )
        lines.append(
            f"| {get_model(ctrl).key} | {step * 1000:g} ms | {len(rs)} | "
            f"{sum(r['checks']['completed'] for r in rs)} | {sum(r['all_met'] for r in rs)} | "
            f"{crashed or '-'} | {missed or '-'} |"
        )
    lines += ["", _TABLE_HEAD, "|" + "---|" * 14]
    return lines + [_row(r) for r in draws]


def feasibility_table() -> list[str]:
    """The paper-feasible derivation as markdown (computed, not typed)."""
    from components.fault_fmu.injector import DISTURBANCES, paper_events

    from ..system import DEFAULT_STOP_TIME
    from ..uav.feasibility import MARGIN, feasible_events

    _, table = feasible_events(paper_events(), DEFAULT_STOP_TIME)
    head = (
        "| window [s] | mass [kg] | rotor effectiveness | asked d_x, d_y, d_z [N] / "
        "d_phi, d_theta, d_psi [N m] | available alone (same order) | rotor commands "
        "for the paper's values [N] | scale | rotor commands used [N] |"
    )
    lines = [
        f"Rotor commands that hold the vehicle level against each window's disturbances "
        f"(Table 1 airframe, F_max = {F_MAX:g} N, headroom {MARGIN:.0%} of F_max on each "
        "side). `available alone` is the largest magnitude on one axis with the others "
        "zero, within [0, F_max].",
        "",
        head,
        "|" + "---|" * 8,
    ]
    for r in table:
        asked = ", ".join(f"{r['asked'][d]:g}" for d in DISTURBANCES)
        avail = ", ".join(f"{r['available'][d]:.2f}" for d in DISTURBANCES)
        eff = ", ".join(f"{e:g}" for e in r["effectiveness"])
        paper = ", ".join(f"{f:.2f}" for f in r["rotor_commands_paper"])
        used = ", ".join(f"{f:.2f}" for f in r["rotor_commands_used"])
        lines.append(
            f"| {r['t_start']:g}-{r['t_end']:g} | {r['mass']:g} | {eff} | {asked} | "
            f"{avail} | {paper} | {r['scale']:g} | {used} |"
        )
    return lines


def write_report(results: list[dict[str, Any]], out: Path) -> Path:
    """``report.md``, ``results.json`` and the figures of the study into ``out``."""
    import pandas as pd

    from .. import plots

    frames = {}
    for r in results:
        if r.get("frame"):
            frames[get_model(r["controller"]).key or r["controller"]] = pd.read_pickle(
                r.pop("frame")
            )
    events = [(25.0, "R1 -25%, R3 -30%"), (40.0, "m = 1.1 kg"), (50.0, "R2 -40%, R4 -40%")]
    titles = {
        "positions": "realistic track, paper-feasible, 1 ms: x, y, z",
        "controls": "realistic track, paper-feasible, 1 ms: u1..u4",
    }
    figs = plots.figure_set(frames, out, events, titles=titles) if frames else []
    lines = [
        "# Realistic track: real rotors, motor lag, ground, sensors, smooth references",
        "",
        "Generated by `uavcosim reproduce realistic` through the built FMUs (five FMUs, "
        "Gauss-Seidel). Track parameters: "
        + "; ".join(
            f"{k}: {', '.join(f'{n}={v!r}' for n, v in p.items())}"
            for k, p in REALISTIC.parameters.items()
            if k != "sensor"
        )
        + "; sensor: RTK-GNSS/AHRS noise and bias (`components/sensor_fmu/sensor.py`).",
        "",
        "Requirements: completes; applied thrust in [0, F_max]; mean |error| over the last "
        "second of each segment (against the set-points) < 0.1 m (x, y, z) and < 0.05 rad "
        "(psi); back in the 0.1 m band within 5 s after each event (against the shaped "
        "reference); touchdowns <= 1 m/s. A missed figure is shown as measured.",
        "",
        _TABLE_HEAD,
        "|" + "---|" * 14,
    ]
    lines += [_row(r) for r in results if r.get("sensor_seed") is None]
    draws = [r for r in results if r.get("sensor_seed") is not None]
    if draws:
        lines += ["", "## Robustness to the sensor-noise draw", ""] + robustness_table(draws)
    lines += ["", "## paper-feasible: what the faulted airframe can hold", ""]
    lines += feasibility_table()
    lines += ["", "## Figures", ""] + [f"![{cap}]({Path(p).name})" for cap, p in figs]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    return report


def reproduce_realistic(
    out: Path,
    fmu_dir: Path,
    quick: bool = False,
    workers: int | None = None,
    progress: Callable[[str], None] = print,
) -> Path:
    """Fly the study in parallel processes and write its report; ``report.md``."""
    from ..build import ensure_fmus

    plan = flights(quick)
    models = list(REALISTIC_LOOP_MODELS) + list(dict.fromkeys(f.controller for f in plan))
    ensure_fmus(models, fmu_dir, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [Job(fly, (f, str(fmu_dir), str(out))) for f in plan]

    def report(done: Finished[dict[str, Any]]) -> None:
        r = done.result
        progress(
            f"[{done.done}/{done.total}] {r['label']}: {r['outcome']['status']}, "
            f"requirements {'met' if r['all_met'] else 'NOT all met'} "
            f"({r['wall_time_s']:.1f} s)"
        )

    return write_report(fan_out(jobs, workers, report), out)
