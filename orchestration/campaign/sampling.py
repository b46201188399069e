"""Samplers over a spec's dimensions: the full grid, seeded Monte Carlo, Latin hypercube.

Monte Carlo and the Latin hypercube first draw unit coordinates ``u`` in [0, 1), one column
per sampled dimension, then map them: a uniform dimension to ``lo + u (hi - lo)``, a set of
values or of rotor sets to its ``floor(u k)``-th member (equal weights).

* ``monte-carlo``: case ``i`` draws its row from ``numpy.random.default_rng([seed, i])``, so
  a case does not depend on ``n``: the first cases of a longer campaign are the same.
* ``lhs``: one generator ``default_rng(seed)``; column ``j`` is ``(perm_j + r) / n`` with a
  random permutation ``perm_j`` of ``0 .. n-1`` and ``r`` uniform in [0, 1): every one of
  the ``n`` equal strata of every dimension holds exactly one case.
* ``grid``: the Cartesian product of the value lists, rotor sets outermost; the second
  rotor's LOE varies only for two-rotor sets.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from .spec import DIMENSIONS, CampaignSpec, Dist, RotorSets

# the sampled case values: dimension -> row column (loe is rotor a's loss of effectiveness)
COLUMN_OF = {"loe": "loe_a", **{k: k for k in DIMENSIONS if k not in ("loe", "rotor_set")}}
VALUE_COLUMNS = tuple(COLUMN_OF.values())


def unit_samples(sampler: str, n: int, d: int, seed: int) -> np.ndarray:
    """Unit coordinates, shape ``(n, d)``, in [0, 1) (``monte-carlo`` or ``lhs``)."""
    if sampler == "monte-carlo":
        u = np.empty((n, d))
        for i in range(n):
            u[i] = np.random.default_rng([seed, i]).random(d)
        return u
    if sampler == "lhs":
        rng = np.random.default_rng(seed)
        u = np.empty((n, d))
        for j in range(d):
            u[:, j] = (rng.permutation(n) + rng.random(n)) / n
        return u
    raise ValueError(f"unit_samples: no unit coordinates for the {sampler!r} sampler")


def case_seed(seed: int, index: int) -> int:
    """The seed of case ``index`` of a campaign seeded with ``seed``, in [0, 2**31) (the
    injector's seed is an FMI Integer)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0]) >> 1


def sampled_columns(spec: CampaignSpec) -> list[str]:
    """The dimensions that take a unit coordinate, in order (``loe_b`` follows ``loe``)."""
    names = [k for k in DIMENSIONS if k in spec.dimensions and k != "loe_b"]
    if "loe" in names:
        names.insert(names.index("loe") + 1, "loe_b")
    return names


def case_values(rotors: tuple[int, ...], values: dict[str, float]) -> dict[str, Any]:
    """One case: ``rotors`` and every value column (NaN where not sampled or not used)."""
    out: dict[str, Any] = {"rotors": tuple(rotors)}
    for dim, col in COLUMN_OF.items():
        out[col] = float(values.get(dim, math.nan))
    if len(rotors) < 2:
        out["loe_b"] = math.nan
    return out


def draw(spec: CampaignSpec) -> list[dict[str, Any]]:
    """The case values of ``spec``, in case order (see the module docstring)."""
    if spec.sampler == "grid":
        return grid(spec)
    dims = spec.dimensions
    names = sampled_columns(spec)
    u = unit_samples(spec.sampler, spec.n, len(names), spec.seed)
    out = []
    for row in u:
        rotors: tuple[int, ...] = ()
        values: dict[str, float] = {}
        for name, x in zip(names, row):
            d = dims[name] if name in dims else dims["loe"]  # loe_b: as loe by default
            if isinstance(d, RotorSets):
                rotors = d.at(float(x))
            else:
                values[name] = d.at(float(x))
        out.append(case_values(rotors, values))
    return out


def grid(spec: CampaignSpec) -> list[dict[str, Any]]:
    """Every point of the grid of ``spec``'s value lists (rotor sets outermost)."""
    dims = spec.dimensions
    rs = dims.get("rotor_set")
    sets = rs.sets if isinstance(rs, RotorSets) else ((),)
    names = [k for k in DIMENSIONS if k in dims and k not in ("rotor_set", "loe_b")]
    axes = [_values(dims[k]) for k in names]
    lb = dims.get("loe_b", dims.get("loe"))
    out = []
    for rotors in sets:
        second = _values(lb) if len(rotors) == 2 and lb is not None else (math.nan,)
        for combo in itertools.product(*axes):
            for b in second:
                values = dict(zip(names, combo))
                if not math.isnan(b):
                    values["loe_b"] = b
                out.append(case_values(rotors, values))
    return out


def _values(d: Any) -> tuple[float, ...]:
    if not isinstance(d, Dist) or d.kind == "uniform":
        raise ValueError("the grid needs fixed values or value lists")
    return d.values
