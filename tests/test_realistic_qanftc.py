"""The realistic QANFTC flight (issue item 7) at 1 ms through the built FMUs.

Realistic track (15 N rotors with motor lag, ground, sensor noise and bias, smooth
references), scenario ``paper-feasible``, the QANFTC's ``REALISTIC`` preset. Requirements and
their definitions: ``orchestration/app/realistic.py``. Every requirement is asserted: it
completes, the applied thrust stays in ``[0, F_max]``, the mean end-of-segment errors are
below 0.1 m and 0.05 rad, every event is recovered within 5 s, and it touches down at or
below 1 m/s. The margin on the 20 s event is small (4.95 s measured), see
``docs/realistic.md``.
"""

from __future__ import annotations

import pytest

from orchestration.app.realistic import RECOVERY_LIMIT, Flight, fly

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
