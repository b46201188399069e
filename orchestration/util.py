"""Small helpers with one home each: JSON-safe values and file hashes."""

from __future__ import annotations

import hashlib
import json
import math
import numbers
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import UavCosimError

_PLAIN = frozenset({str, int, bool, type(None)})  # leaves that are already plain JSON


def to_jsonable(obj: Any) -> Any:
    """Convert a nested structure to plain JSON types.

    Parameters
    ----------
    obj : any
        Nested dicts, lists, tuples and numpy arrays of numbers, numpy scalars, bools,
        strings, paths and None.

    Returns
    -------
    any
        The same structure with string keys and ``float``/``int``/``bool``/``str``/``None``
        leaves (NaN and infinities become ``None``, paths strings), which
        ``json.dumps(..., allow_nan=False)`` accepts. Anything else raises
        :class:`~orchestration.errors.UavCosimError` naming its type.
    """
    # exact types first, leaves inline: a summary with a large event list holds millions
    kind = type(obj)
    if kind in _PLAIN:
        return obj
    if kind is float:
        return obj if obj - obj == 0.0 else None  # NaN and infinities give NaN
    if kind is dict:
        return {
            (k if type(k) is str else str(k)): (
                v if (tv := type(v)) in _PLAIN or (tv is float and v - v == 0.0) else _leaf(v)
            )
            for k, v in obj.items()
        }
    if kind is list or kind is tuple:
        return [
            v if (tv := type(v)) in _PLAIN or (tv is float and v - v == 0.0) else _leaf(v)
            for v in obj
        ]
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [to_jsonable(v) for v in obj.tolist()]
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, numbers.Integral):
        return int(obj)
    if isinstance(obj, numbers.Real):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    raise UavCosimError(f"cannot serialise {type(obj).__name__} {obj!r} to JSON")


def _leaf(v: Any) -> Any:
    """:func:`to_jsonable` of ``v``, without a nested call for a plain leaf."""
    kind = type(v)
    if kind in _PLAIN:
        return v
    if kind is float:
        return v if v - v == 0.0 else None
    return to_jsonable(v)


def short_repr(v: Any, limit: int = 60) -> str:
    """``repr(v)`` cut to ``limit`` characters: a value inside a one-line message (a huge
    integer or nested table stays short)."""
    text = repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


LONG_LIST = 1000  # a JSON list with more elements is written one compact element per line


def json_text(obj: Any, indent: int = 2) -> str:
    """``json.dumps(obj, indent=indent)`` of a JSON-safe value (string keys), fast on long
    lists.

    The text is exactly that of ``json.dumps`` except inside lists longer than
    ``LONG_LIST``: there each element is written compactly on its own line (by the C
    encoder), since the pure-Python indenting encoder takes minutes over the millions of
    values of, say, a summary with a 200,000-event scenario. The result is valid JSON
    either way.
    """
    out: list[str] = []
    _json_chunks(obj, 0, indent, out)
    return "".join(out)


def _json_chunks(obj: Any, level: int, indent: int, out: list[str]) -> None:
    if isinstance(obj, dict) and obj:
        inner = "\n" + " " * (indent * (level + 1))
        out.append("{")
        for i, (k, v) in enumerate(obj.items()):
            out.append(("," if i else "") + inner + json.dumps(str(k)) + ": ")
            _json_chunks(v, level + 1, indent, out)
        out.append("\n" + " " * (indent * level) + "}")
    elif isinstance(obj, list) and obj:
        inner = "\n" + " " * (indent * (level + 1))
        out.append("[")
        if len(obj) > LONG_LIST:
            out.append(inner + ("," + inner).join(map(_compact, obj)))
        else:
            for i, v in enumerate(obj):
                out.append(("," if i else "") + inner)
                _json_chunks(v, level + 1, indent, out)
        out.append("\n" + " " * (indent * level) + "]")
    else:
        out.append(json.dumps(obj))


def _compact_encoder() -> Callable[[Any], str]:
    """``json.dumps`` with the default separators, through the C encoder when there is one
    (one call per list element costs far less than ``json.dumps``)."""
    from json import encoder

    make = getattr(encoder, "c_make_encoder", None)  # not in the typeshed stubs
    if make is None:  # pragma: no cover - CPython always has it
        return json.dumps
    c = make(
        None, json.JSONEncoder().default, encoder.encode_basestring_ascii, None,
        ": ", ", ", False, False, True,
    )  # fmt: skip
    return lambda obj: "".join(c(obj, 0))


_compact = _compact_encoder()


def sha256_file(path: Path | str) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
