"""Input checks that raise ValueError naming the parameter and its allowed range."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def check_range(
    name: str,
    value: float,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
    allow_inf: bool = False,
) -> float:
    """Return float(value) or raise ``ValueError("<name>=... must be in ...")``. Text and
    booleans are not numbers (``"1e9"`` or ``true`` in a TOML file is a mistake, not a value)."""
    if not _is_real(value):
        raise ValueError(f"{name}={value!r} is not a number")
    v = float(value)
    lo_ok = v > low if low_open else v >= low
    hi_ok = v < high if high_open else v <= high
    finite_ok = math.isfinite(v) or (allow_inf and v == math.inf)
    if not (lo_ok and hi_ok and finite_ok):
        lb = "(" if low_open or math.isinf(low) else "["
        hb = ")" if high_open or (math.isinf(high) and not allow_inf) else "]"
        raise ValueError(f"{name}={value!r} is out of range: allowed {lb}{low:g}, {high:g}{hb}")
    return v


def check_positive(name: str, value: float, *, allow_inf: bool = False) -> float:
    return check_range(name, value, low=0.0, low_open=True, allow_inf=allow_inf)


def check_nonnegative(name: str, value: float, *, allow_inf: bool = False) -> float:
    return check_range(name, value, low=0.0, allow_inf=allow_inf)


def _is_real(value: object) -> bool:
    if isinstance(value, np.ndarray):  # a 0-d array, e.g. np.float64(1) after arithmetic
        return value.ndim == 0 and value.dtype.kind in "iuf"
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def check_int(name: str, value: int, *, low: int, high: int | None = None) -> int:
    if not _is_real(value) or not float(value).is_integer():
        raise ValueError(f"{name}={value!r} must be an integer")
    v = int(value)
    if v < low or (high is not None and v > high):
        hi = "∞" if high is None else str(high)
        raise ValueError(f"{name}={value!r} is out of range: allowed integers {low}..{hi}")
    return v


def check_choice(name: str, value: str, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ValueError(f"{name}={value!r} is not one of {', '.join(map(repr, choices))}")
    return value


def _numbers_only(value: object) -> bool:
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf"
    if isinstance(value, Sequence) and not isinstance(value, str):
        return all(_numbers_only(v) for v in value)
    return _is_real(value)


def number_array(name: str, value: object, what: str = "numbers") -> np.ndarray:
    """``value`` as a float array, or a ValueError naming ``name`` (text, booleans, ragged lists)."""
    if _numbers_only(value):
        try:
            return np.asarray(value, dtype=float)
        except ValueError:  # ragged nesting
            pass
    raise ValueError(f"{name}={value!r} must be {what}")


def per_item_array(
    name: str, value: float | Sequence[float], n: int, *, positive: bool = False, allow_inf: bool = False
) -> np.ndarray:
    """A scalar broadcast to ``n`` items, or a sequence of exactly ``n`` values, each checked."""
    arr = np.atleast_1d(number_array(name, value, f"a number or a sequence of {n} numbers"))
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or a sequence of {n} values, got {arr.size}")
    check = check_positive if positive else check_nonnegative
    for i, v in enumerate(arr):
        check(f"{name}[{i}]", v, allow_inf=allow_inf)
    return arr


# --- public API arguments: a TypeError for a wrong type, a ValueError for a value out of range, both naming
# the argument, before any compiled code sees it (a float where the step loop wants an integer would compile
# a new specialisation; a negative stride corrupts memory).
INT64_SAFE = 2**31  #: counts and strides above this are refused (their products must fit an int64)


def whole_number(name: str, value: object, *, low: int = 0, high: int = INT64_SAFE) -> int:
    """``value`` as an ``int`` if it is an integer type (``int``, ``numpy.integer``; not ``bool``, not a
    float, not even 10.0) in ``low``..``high``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r:.40}")
    v = int(value)
    if not low <= v <= high:
        raise ValueError(f"{name}={v} is out of range: allowed integers {low}..{high}")
    return v


def flag(name: str, value: object) -> bool:
    """``value`` if it is a ``bool`` (or ``numpy.bool_``)."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__} {value!r:.40}")
    return bool(value)


def real_number(name: str, value: object, *, low: float = -math.inf, high: float = math.inf,
                low_open: bool = False) -> float:
    """``value`` as a finite ``float`` in [``low``, ``high``] (``(low, high]`` with ``low_open``): a
    ``TypeError`` for text, ``None``, booleans, sequences; a ``ValueError`` for NaN, ±inf or out of range."""
    if not _is_real(value):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r:.40}")
    return check_range(name, value, low=low, high=high, low_open=low_open)


def instance_of(name: str, value: object, kind: type | tuple[type, ...], what: str) -> object:
    """``value`` if it is a ``kind``, else a ``TypeError`` saying ``what`` it must be."""
    if not isinstance(value, kind):
        raise TypeError(f"{name} must be {what}, got {type(value).__name__} {value!r:.40}")
    return value


def check_advance(n_steps: object, every: object, keep_states: object, state_every: object) -> tuple[int, int]:
    """``Stepper.advance``'s arguments: ``n_steps`` an integer >= 0 (any size: the run's end bounds it),
    ``every`` and ``state_every`` integers >= 1, ``keep_states`` a bool. Returns (n_steps, every)."""
    if isinstance(n_steps, bool | np.bool_) or not isinstance(n_steps, int | np.integer):
        raise TypeError(f"n_steps must be an integer, got {type(n_steps).__name__} {n_steps!r:.40}")
    if n_steps < 0:
        raise ValueError(f"n_steps={int(n_steps)} is out of range: allowed integers >= 0")
    flag("keep_states", keep_states)
    ev = whole_number("every", every, low=1)
    whole_number("state_every", state_every, low=1)
    return int(n_steps), ev


def check_stepper(model: object, start: object, engine: object, engines: Sequence[str]) -> None:
    """``Stepper``'s arguments: a ``TrackModel``, ``start`` None, "static" or "rest", a known ``engine``."""
    from .model.params import START_CHOICES
    from .model.track_model import TrackModel

    instance_of("model", model, TrackModel, "a solver.model.track_model.TrackModel (TrackModel(scenario))")
    if start is not None:
        instance_of("start", start, str, f"None or one of {', '.join(map(repr, START_CHOICES))}")
        check_choice("start", start, START_CHOICES)
    if not isinstance(engine, str) or engine not in engines:
        raise ValueError(f"engine must be one of {tuple(engines)}, got {engine!r:.40}")


def check_wheel_positions(x: object, n_wheels: int) -> np.ndarray:
    """Wheel positions [m]: finite numbers, one per wheel (shape (n_wheels,) or (k, n_wheels))."""
    if not _numbers_only(x):
        raise TypeError(f"x must be wheel positions [m] (numbers), got {type(x).__name__} {x!r:.40}")
    arr = np.atleast_2d(number_array("x", x, "wheel positions [m]"))
    if arr.ndim != 2 or arr.shape[1] != n_wheels or arr.shape[0] == 0:
        raise ValueError(f"x must hold {n_wheels} wheel position(s) per row, got shape {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("x must be finite wheel positions [m], got NaN or inf")
    return arr


def few(names: Sequence[str], n: int = 5) -> str:
    """At most ``n`` of ``names``, then how many more: an error message stays one short line."""
    names = list(names)
    shown = ", ".join(repr(x)[:40] if not isinstance(x, str) else x[:40] for x in names[:n])
    return shown + (f" and {len(names) - n} more" if len(names) > n else "")


def control_characters(text: str) -> list[str]:
    """The control (and other unprintable) characters in ``text``, as escapes (``\\x01``)."""
    import unicodedata

    return [repr(c)[1:-1] for c in text if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co", "Cn")]


def check_name(name: str, value: object) -> str:
    """A name (a scenario's, a file stem): text without control characters."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{name}={value!r:.60} must be a non-empty text")
    bad = control_characters(value)
    if bad:
        raise ValueError(f"{name}={value!r:.60} holds control characters ({few(sorted(set(bad)), 3)}): "
                         "use letters, digits, '-', '_' and '.'")
    return value
