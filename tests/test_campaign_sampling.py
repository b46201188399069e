"""Samplers, checked as properties over many seeds: bounds, reproducibility, grid size,
Latin hypercube stratification, and the rotor sets."""

from __future__ import annotations

import itertools
import math
from collections import Counter

import numpy as np
import pytest

from orchestration.campaign.defaults import ROTOR_CLASSES
from orchestration.campaign.sampling import case_seed, draw, unit_samples
from orchestration.campaign.spec import parse_spec

DIMS = {
    "rotor_set": ["single", "adjacent", "opposite"],
    "loe": {"uniform": [0.1, 0.9]},
    "loe_b": {"uniform": [0.0, 0.3]},
    "bias": {"uniform": [-0.5, 0.5]},
    "fault_time": {"uniform": [10.0, 60.0]},
    "gust_magnitude": {"uniform": [0.0, 3.0]},
    "gust_direction": {"uniform": [0.0, 6.0]},
    "gust_start": {"uniform": [5.0, 20.0]},
    "gust_duration": {"uniform": [0.5, 2.0]},
    "drop_mass": {"uniform": [0.1, 0.7]},
    "drop_time": {"uniform": [30.0, 45.0]},
}
BOUNDS = {"loe_a": "loe", **{k: k for k in DIMS if k not in ("rotor_set", "loe")}}
ALL_SETS = {s for sets in ROTOR_CLASSES.values() for s in sets}


def spec(sampler="monte-carlo", n=50, seed=0, dims=None):
    return parse_spec(
        {
            "controllers": ["pid"],
            "sampler": sampler,
            "n": n,
            "seed": seed,
            "dimensions": dims or DIMS,
        },
        "<test>",
    )


@pytest.mark.parametrize("sampler", ["monte-carlo", "lhs"])
@pytest.mark.parametrize("seed", range(8))
def test_every_value_is_inside_its_bounds(sampler, seed):
    for v in draw(spec(sampler, 40, seed)):
        assert v["rotors"] in ALL_SETS
        for col, dim in BOUNDS.items():
            lo, hi = DIMS[dim]["uniform"]
            if col == "loe_b" and len(v["rotors"]) == 1:
                assert math.isnan(v[col])
            else:
                assert lo <= v[col] <= hi, (col, v[col])


@pytest.mark.parametrize("sampler", ["monte-carlo", "lhs", "grid"])
def test_a_seed_reproduces_its_cases_and_another_seed_does_not(sampler):
    if sampler == "grid":
        dims = {"rotor_set": ["single"], "loe": {"values": [0.2, 0.4]}, "fault_time": 5.0}
        assert draw(spec("grid", 8, 1, dims)) == draw(spec("grid", 8, 2, dims))  # no chance
        return
    a, b = draw(spec(sampler, 30, 5)), draw(spec(sampler, 30, 5))
    c = draw(spec(sampler, 30, 6))
    key = lambda cs: [(v["rotors"], v["loe_a"], v["fault_time"]) for v in cs]  # noqa: E731
    assert key(a) == key(b) and key(a) != key(c)


def test_a_monte_carlo_case_does_not_depend_on_n():
    short, long = draw(spec("monte-carlo", 10, 3)), draw(spec("monte-carlo", 40, 3))
    assert repr(short) == repr(long[:10])
    assert len({case_seed(3, i) for i in range(1000)}) == 1000


@pytest.mark.parametrize("n", [1, 2, 7, 50])
@pytest.mark.parametrize("seed", range(5))
def test_the_latin_hypercube_has_one_point_per_stratum_of_every_dimension(n, seed):
    u = unit_samples("lhs", n, 6, seed)
    assert u.shape == (n, 6) and ((0 <= u) & (u < 1)).all()
    for j in range(6):
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))
    cases = draw(spec("lhs", n, seed))
    lo, hi = DIMS["fault_time"]["uniform"]
    strata = sorted(int((v["fault_time"] - lo) / (hi - lo) * n) for v in cases)
    assert strata == list(range(n))


def test_monte_carlo_coordinates_are_uniform():
    u = unit_samples("monte-carlo", 4000, 3, 0)
    for j in range(3):  # Kolmogorov-Smirnov distance against U[0, 1): 1.63/sqrt(n) at 1 %
        x = np.sort(u[:, j])
        d = np.max(np.abs(x - np.arange(1, x.size + 1) / x.size))
        assert d < 1.63 / math.sqrt(x.size)


def test_rotor_sets_are_drawn_with_equal_weights_and_the_classes_are_right():
    assert ROTOR_CLASSES["opposite"] == ((1, 3), (2, 4))  # eq. (3): u2 = F1 - F3, u3 = F4 - F2
    assert all(abs(a - b) in (1, 3) for a, b in ROTOR_CLASSES["adjacent"])
    counts = Counter(v["rotors"] for v in draw(spec("lhs", 1000, 1)))
    assert set(counts) == ALL_SETS and all(c == 100 for c in counts.values())  # 10 sets


def test_the_grid_is_the_full_product_with_loe_b_only_on_pairs():
    dims = {
        "rotor_set": ["single", "1+3"],
        "loe": {"values": [0.1, 0.5, 0.9]},
        "loe_b": {"linspace": [0.0, 0.2, 2]},
        "fault_time": {"values": [10.0, 20.0]},
        "drop_mass": 0.5,
        "drop_time": 30.0,
    }
    s = parse_spec({"controllers": ["pid"], "sampler": "grid", "dimensions": dims}, "<test>")
    cases = draw(s)
    assert s.n == len(cases) == 4 * 3 * 2 + 1 * 3 * 2 * 2
    want = {
        ((r,), a, math.nan, t) for r in (1, 2, 3, 4) for a in (0.1, 0.5, 0.9) for t in (10.0, 20.0)
    } | {
        ((1, 3), a, b, t)
        for a, b, t in itertools.product((0.1, 0.5, 0.9), (0.0, 0.2), (10.0, 20.0))
    }
    got = {(v["rotors"], v["loe_a"], v["loe_b"], v["fault_time"]) for v in cases}
    norm = lambda s: {(r, a, "nan" if math.isnan(b) else b, t) for r, a, b, t in s}  # noqa: E731
    assert norm(got) == norm(want)
    assert all(v["drop_mass"] == 0.5 and v["drop_time"] == 30.0 for v in cases)
    assert all(math.isnan(v["bias"]) and math.isnan(v["gust_magnitude"]) for v in cases)


def test_values_are_drawn_among_the_listed_ones():
    dims = {"rotor_set": ["2"], "loe": {"values": [0.3, 0.6]}, "fault_time": 12.5}
    cases = draw(spec("lhs", 100, 2, dims))
    assert Counter(v["loe_a"] for v in cases) == {0.3: 50, 0.6: 50}
    assert {v["fault_time"] for v in cases} == {12.5} and {v["rotors"] for v in cases} == {(2,)}
