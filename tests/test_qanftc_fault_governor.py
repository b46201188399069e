"""The QANFTC's fault-accommodating reference governor (departure ``fault_trim``).

Oracles: a healthy hover never latches; a strong single-rotor loss in hover latches it
within seconds; and the single-rotor landing case that crashed without the governor (rotor
1 losing 64 % at 23.05 s: a ground impact at about 50.6 s) survives with it. The paper's
own flights are guarded bit for bit by ``test_paper_flights_bitwise.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestration.scenario import Scenario
from orchestration.uav.tracks import PAPER


def _fly(scenario: Scenario, params=None, step=0.01):
    from orchestration.app.realistic import in_process_system
    from orchestration.engine.master import simulate

    return simulate(in_process_system("QANFTC", scenario, step, params, track=PAPER))


HOVER = [[0.0, 0.0, 0.0, 2.0, 0.0]]


def _saved_landing(name: str, rotor: str, t: float, loss: float):
    """The flight of one rotor loss on the Table 3 references, after checking that without
    the governor it hits the ground in the 50 s landing, and that with it, it completes."""
    case = Scenario(name, events=[{"time": t, "target": rotor, "action": "loss", "value": loss}])
    without = _fly(case, {"fault_trim": 0.0})
    assert without.outcome.status == "crashed" and 50.0 < without.outcome.time < 51.5
    with_it = _fly(case)
    assert with_it.outcome.status == "completed"
    return with_it


@pytest.mark.integration
def test_a_healthy_hover_never_latches_and_a_rotor_loss_does():
    healthy = _fly(Scenario("hover-test", references=HOVER, stop_time=20.0))
    d = healthy.data
    assert d["controller.diag.fault_latched"].max() == 0.0
    assert d["controller.diag.trim_lp"].max() < 0.1
    loss = [{"time": 8.0, "target": "rotor1", "action": "loss", "value": 0.6}]
    faulty = _fly(Scenario("hover-loss", references=HOVER, events=loss, stop_time=20.0))
    f = faulty.data
    latched = f["time"][f["controller.diag.fault_latched"] > 0.5]
    assert len(latched) and 8.0 < latched.iloc[0] < 16.0  # measured 14.9 s at 10 ms
    # a weaker loss stays below the threshold: its trim is the weak rotor's, g / (1 - g)
    mild = [{"time": 8.0, "target": "rotor1", "action": "loss", "value": 0.25}]
    m = _fly(Scenario("hover-mild", references=HOVER, events=mild, stop_time=30.0)).data
    assert m["controller.diag.fault_latched"].max() == 0.0
    assert m["controller.diag.trim_lp"].iloc[-1] == pytest.approx(0.25 / 0.75, rel=0.3)
    # a constant set-point is passed through the latched prefilter unchanged
    tail = f[f["time"] > latched.iloc[0]]
    assert np.array_equal(tail["controller.diag.z_ref_f"], tail["reference.z_ref"])


@pytest.mark.integration
def test_the_governor_saves_the_single_rotor_landing():
    with_it = _saved_landing("rotor1-064", "rotor1", 23.05, 0.637)
    latched = with_it.data["controller.diag.fault_latched"].to_numpy()
    t = with_it.data["time"].to_numpy()
    assert 23.05 < t[np.argmax(latched > 0.5)] < 50.0  # it latched before the landing step


@pytest.mark.integration
def test_a_fault_just_before_a_step_has_the_step_prefiltered():
    """Campaign case ``c0036``: rotor 4 loses 54 % 0.15 s before the 6 m landing step, too
    late for the slow low-pass; the step consults the fast one and is prefiltered."""
    d = _saved_landing("rotor4-054-late", "rotor4", 49.8507, 0.5375).data
    t = d["time"].to_numpy()
    latched = d["controller.diag.fault_latched"].to_numpy()
    k = int(np.argmax(t > 50.0 - 1e-9))  # the step's tick: it latches in that step
    assert latched[k - 1] == latched[k] == 0.0 and latched[k + 1] == 1.0
    assert d["controller.diag.trim_lp"].iloc[k] < 0.5  # too late for the slow low-pass
    z_f = d["controller.diag.z_ref_f"].to_numpy()
    assert d["reference.z_ref"].iloc[k] == 0.0 and z_f[k] == 6.0  # from the last set-point
    assert np.all(np.diff(z_f[k:]) <= 0.0) and np.max(np.abs(np.diff(z_f[k:]))) < 0.05
