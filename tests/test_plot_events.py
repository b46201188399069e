"""Event marks in the figures: tagged one by one, or one line collection when there are
too many to tag (a 10,000-event scenario would otherwise make 30,000 artists)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from PIL import Image

from orchestration import plots


def _run(n: int = 2001) -> pd.DataFrame:
    t = np.linspace(0.0, 10.0, n)
    cols = {"time": t}
    for a in ("x", "y", "z"):
        cols[f"plant.{a}"] = np.sin(t)
        cols[f"reference.{a}_ref"] = np.ones_like(t)
    return pd.DataFrame(cols)


def _events(n: int) -> list[dict]:
    times = np.random.default_rng(3).uniform(0.0, 10.0, n)
    return [{"time": float(te), "target": "rotor1", "action": "loe", "value": 0.1} for te in times]


def _marks(monkeypatch, n_events: int) -> tuple[list, str]:
    """(per axis: the event lines (grey 0.45) and line collections, the key under the figure)."""
    seen: dict = {}
    orig = plots._draw_events

    def spy(axes, events):
        orig(axes, events)
        seen["axes"] = [
            ([ln for ln in ax.get_lines() if ln.get_color() == "0.45"], list(ax.collections))
            for ax in axes
        ]
        sup = axes[0].get_figure()._supxlabel
        seen["key"] = sup.get_text() if sup is not None else ""

    monkeypatch.setattr(plots, "_draw_events", spy)
    return seen  # type: ignore[return-value]


def test_a_few_events_are_tagged_one_by_one(monkeypatch, tmp_path):
    seen = _marks(monkeypatch, 3)
    path = plots.plot_positions(_run(), tmp_path / "p.png", events=_events(3))
    assert all(len(lines) == 3 and not coll for lines, coll in seen["axes"])
    assert seen["key"].count(" s: ") == 3 and "E3" in seen["key"]
    assert Image.open(path).size[0] > 0


def test_thousands_of_events_are_one_collection_per_axis(monkeypatch, tmp_path):
    n = 10_000
    seen = _marks(monkeypatch, n)
    path = plots.plot_positions(_run(), tmp_path / "p.png", events=_events(n))
    for lines, coll in seen["axes"]:
        assert lines == [] and len(coll) == 1
        assert len(coll[0].get_segments()) == n  # every event is drawn, none tagged
    assert seen["key"].startswith(f"{n} events from ") and "E1" not in seen["key"]
    assert Image.open(path).size[0] > 0
