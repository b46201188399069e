"""Master algorithm on tiny mock FMUs: exact tick clock, zero delay (Gauss-Seidel),
one step of delay per link (Jacobi), algebraic loops, FMU errors and cleanup."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from orchestration.errors import SystemFileError
from orchestration.master import simulate
from orchestration.system import Connection, Instance, System


def chain(mock_fmus, algorithm, n_links=3, step=0.1, stop=2.0):
    inst = {"clock": Instance("clock", fmu=mock_fmus["Clock"])}
    conns = []
    prev = "clock"
    # declared in reverse so that the order must come from the dependencies
    for i in range(n_links, 0, -1):
        inst[f"p{i}"] = Instance(f"p{i}", fmu=mock_fmus["Pass"])
    for i in range(1, n_links + 1):
        conns.append(Connection(prev, "y", f"p{i}", "u"))
        prev = f"p{i}"
    return System("chain", inst, conns, step=step, stop_time=stop, algorithm=algorithm)


def test_time_is_exactly_k_h(mock_fmus):
    r = simulate(chain(mock_fmus, "gauss-seidel", step=0.1, stop=7.0))
    k = np.arange(71)
    assert np.array_equal(r.data["time"].to_numpy(), 0.0 + k * 0.1)
    # the clock FMU reports currentCommunicationPoint + stepSize of its last doStep:
    # the master passed t_(k-1) = (k-1) h exactly, not an accumulated sum
    expected = np.concatenate([[0.0], (k[:-1] * 0.1) + 0.1])
    assert np.array_equal(r.data["clock.y"].to_numpy(), expected)
    accumulated = np.concatenate([[0.0], np.cumsum(np.full(70, 0.1))])
    assert not np.array_equal(accumulated, k * 0.1)  # the check above can tell them apart


def test_gauss_seidel_has_zero_delay(mock_fmus):
    r = simulate(chain(mock_fmus, "gauss-seidel"))
    assert r.order == ["clock", "p1", "p2", "p3"]
    clock = r.data["clock.y"].to_numpy()
    assert np.allclose(clock, r.data["time"], rtol=0, atol=1e-12)
    for i in (1, 2, 3):
        assert np.array_equal(r.data[f"p{i}.y"].to_numpy(), clock)


def test_jacobi_delays_one_step_per_link(mock_fmus):
    h = 0.1
    r = simulate(chain(mock_fmus, "jacobi", step=h))
    clock = r.data["clock.y"].to_numpy()
    for i in (1, 2, 3):
        y = r.data[f"p{i}.y"].to_numpy()
        expected = np.concatenate([np.zeros(i), clock[:-i]])
        assert np.array_equal(y, expected), f"p{i}"


def test_algebraic_loop_is_refused(mock_fmus):
    inst = {"a": Instance("a", fmu=mock_fmus["Pass"]), "b": Instance("b", fmu=mock_fmus["Pass"])}
    s = System("loop", inst, [Connection("a", "y", "b", "u"), Connection("b", "y", "a", "u")],
               step=0.1, stop_time=1.0)
    with pytest.raises(SystemFileError, match="algebraic loop"):
        simulate(s)
    # Jacobi has no ordering problem with the same loop
    s.algorithm = "jacobi"
    assert simulate(s).outcome.status == "completed"


def test_fmu_exception_is_reported_with_instance_time_and_message(mock_fmus, tmp_path):
    # clock drives p1 through a negated path: u = clock.y, which we make fail by a start
    # value below -1: the Pass mock raises in do_step when u < -1.
    inst = {"src": Instance("src", fmu=mock_fmus["Clock"]),
            "bad": Instance("bad", fmu=mock_fmus["Pass"], parameters={})}
    s = System("fail", inst, [], step=0.1, stop_time=2.0)
    # no connection: 'bad' keeps u = 0 -> completes
    assert simulate(s).outcome.status == "completed"

    from orchestration import units as U
    original = U.FmuUnit.initialize

    def init_with_bad_input(self, t0, stop):
        original(self, t0, stop)
        if self.name == "bad":
            self.input_setter([0])([-5.0])
    U.FmuUnit.initialize = init_with_bad_input
    try:
        r = simulate(s, csv_path=tmp_path / "ts.csv")
    finally:
        U.FmuUnit.initialize = original
    assert r.outcome.status == "error"
    assert r.outcome.time == 0.0
    assert "'bad'" in r.outcome.reason and "fmi2DoStep" in r.outcome.reason
    assert "mock failure: u = -5.0 < -1" in r.outcome.reason
    # the row computed before the failure is kept on disk
    df = pd.read_csv(tmp_path / "ts.csv")
    assert len(df) == 1 and df["time"].iloc[0] == 0.0


def test_results_stream_to_disk_in_chunks(mock_fmus, tmp_path):
    r = simulate(chain(mock_fmus, "gauss-seidel", step=0.001, stop=12.0),
                 csv_path=tmp_path / "ts.csv")
    df = pd.read_csv(tmp_path / "ts.csv")
    assert len(df) == 12001 == len(r.data)
    assert list(df.columns) == ["time", "clock.y", "p3.y", "p2.y", "p1.y"]
    assert np.array_equal(df["time"].to_numpy(), r.data["time"].to_numpy())


def test_record_every_decimates_but_keeps_the_last_row(mock_fmus):
    r = simulate(chain(mock_fmus, "gauss-seidel", step=0.1, stop=1.0), record_every=3)
    assert np.allclose(r.data["time"], [0.0, 0.3, 0.6, 0.9, 1.0])
