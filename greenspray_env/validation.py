"""Construction-time checks of the config dataclasses: finiteness, sign and range, naming the field.

Every numeric field of a config (annotated ``int``, ``float``, ``float | None`` or ``tuple[float, ...]``)
must hold real numbers (not bools, strings or complex), finite, and by default >= 0: these configs
hold distances, durations, speeds, rates, gains, weights and counts. :func:`check_fields` takes the
exceptions: ``positive`` (> 0), ``signed`` (any finite value), ``counts`` (whole numbers >= 1) and
``ranges`` (name -> (low, high), both inclusive). All problems go into one ``ValueError``.

``planners/validation.py`` is the same function for the planners' configs (planners never import
the env, so the two packages each keep their copy; ``tests/test_config_validation.py`` holds the
two to the same code).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import fields
from typing import Any

import numpy as np


def _is_real(v: Any) -> bool:
    """A Python or numpy real scalar (``np.int64(32)``, ``np.float32(1.4)``); bools (Python's and
    numpy's) are not numbers here."""
    return isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool | np.bool_)


def _is_whole(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _plain(v: Any) -> Any:
    """A numpy scalar as the Python number it equals (configs hold plain numbers); anything else as is."""
    return v.item() if isinstance(v, np.integer | np.floating) else v


def check_fields(
    obj: Any,
    positive: Iterable[str] = (),
    signed: Iterable[str] = (),
    counts: Iterable[str] = (),
    ranges: Mapping[str, tuple[float, float]] | None = None,
    nonnegative: bool = True,
) -> None:
    """Raise ``ValueError("invalid Cls: field=value must be ...; ...")`` for every bad numeric field.

    ``nonnegative=False``: a field named nowhere may be any finite number. Numpy scalars are real
    numbers too (``np.int64(32)`` where an int goes); a field that holds one is set to the Python
    number it equals, so the config holds plain numbers."""
    positive, signed, counts, ranges = set(positive), set(signed), set(counts), dict(ranges or {})
    cls = type(obj).__name__
    problems = []
    for f in fields(obj):
        kind = str(f.type)
        if not re.search(r"\b(int|float)\b", kind) or "Literal" in kind or "tuple[tuple" in kind:
            continue
        v = getattr(obj, f.name)
        if v is None and "None" in kind:
            continue
        values = v if "tuple" in kind and isinstance(v, tuple) else (v,)
        if "tuple" in kind and not isinstance(v, tuple):
            problems.append(f"{f.name}={v!r} must be a tuple of numbers")
            continue
        for x in values:
            integer = "int" in kind and "float" not in kind
            p = _problem(f.name, x, positive, signed if nonnegative else None, counts, ranges, integer)
            if p:
                problems.append(f"{f.name}={x!r} {p}")
                break
        else:
            if any(isinstance(x, np.integer | np.floating) for x in values):  # kept as the Python number
                object.__setattr__(obj, f.name, tuple(map(_plain, v)) if isinstance(v, tuple) else _plain(v))
    if problems:
        raise ValueError(f"invalid {cls}: " + "; ".join(problems))


def _problem(name, x, positive, signed, counts, ranges, integer) -> str | None:
    if not _is_real(x):
        return f"must be a real number, got {type(x).__name__}"
    if integer and not _is_whole(x):
        return "must be a whole number"
    if not math.isfinite(x):
        return "must be finite"
    if name in counts and not (_is_whole(x) and x >= 1):
        return "must be a whole number >= 1"
    if name in ranges:
        lo, hi = ranges[name]
        return None if lo <= x <= hi else f"must be in [{lo:g}, {hi:g}]"
    if name in positive:
        return None if x > 0 else "must be > 0"
    if signed is None or name in signed:
        return None
    return None if x >= 0 else "must be >= 0"
