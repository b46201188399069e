"""The realistic QANFTC flight (issue item 7) at 1 ms through the built FMUs.

Realistic track (15 N rotors with motor lag, ground, sensor noise and bias, smooth
references), scenario ``paper-feasible``, the QANFTC's ``REALISTIC`` preset. Requirements and
their definitions: ``orchestration/app/realistic.py``. Every requirement is asserted: it
completes, the applied thrust stays in ``[0, F_max]``, the mean end-of-segment errors are
below 0.1 m and 0.05 rad, every event is recovered within 5 s, and it touches down at or
below 1 m/s. The margin on the 20 s event is small (4.92 s measured), see
``docs/realistic.md``. At 10 ms (in-process, the same component code): two sensor-noise
draws that crashed with Table 2's attitude learning rate complete with the preset.
"""

from __future__ import annotations

import pytest

from orchestration.app.realistic import RECOVERY_LIMIT, Flight, fly, judge_in_process

pytestmark = pytest.mark.integration


def test_realistic_qanftc_paper_feasible_1ms(fmu_dir, tmp_path):
    r = fly(Flight("QANFTC", "paper-feasible", 0.001), str(fmu_dir), str(tmp_path))
    c = r["checks"]
    assert c["completed"], r["outcome"]
    assert c["thrust_in_limits"], r["thrust_applied"]
    assert c["eos_mean"], r["eos_mean_worst"]
    assert c["touchdown"], r["touchdowns"]
    assert set(r["recovery"]) == {"15", "20", "25", "40", "50"}, r["recovery"]
    for event, v in r["recovery"].items():
        assert v is not None and v <= RECOVERY_LIMIT, (event, r["recovery"])
    assert r["all_met"]


def _fly_10ms(seed: int, params=None) -> dict:
    """paper-feasible at 10 ms in the realistic track with sensor seed ``seed``, judged."""
    return judge_in_process("QANFTC", "paper-feasible", 0.010, params, sensor_seed=seed)


def test_realistic_qanftc_10ms_holds_the_noise_draws_that_crashed_table_2s_attitude_learning():
    # sensor seeds 1 and 3 climbed away after the payload drop (47.4 s, 48.4 s) with the
    # attitude RBF learning rate of Table 2 (gamma 0.35); the preset's slower attitude
    # integral keeps both in the air and inside the end-of-segment bands
    table2 = _fly_10ms(1, {"gamma_phi": 0.35, "gamma_theta": 0.35})
    assert table2["outcome"]["status"] == "crashed" and 45.0 < table2["outcome"]["time"] < 52.0
    for seed in (1, 3):
        r = _fly_10ms(seed)
        c = r["checks"]
        assert c["completed"], (seed, r["outcome"])
        assert c["thrust_in_limits"] and c["touchdown"], (seed, r["thrust_applied"])
        assert c["eos_mean"], (seed, r["eos_mean_worst"])
