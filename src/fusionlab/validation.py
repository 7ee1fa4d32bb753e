"""Parameter checks shared by every component's ``__init__``.

Each raises :class:`fusionlab.errors.ParameterError` naming the parameter, the
accepted range and the value given; the scenario loader shows that message with
the file and key path.
"""

from __future__ import annotations

import math
import numbers

from .errors import ParameterError


def check_number(
    name: str,
    value: object,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """A finite real number within the interval; returns it as a float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    v = float(value)
    too_low = v <= low if low_open else v < low
    too_high = v >= high if high_open else v > high
    if not math.isfinite(v) or too_low or too_high:
        if high == math.inf and low == -math.inf:
            need = "a finite number"
        elif high == math.inf:
            need = f"a finite number {'>' if low_open else '>='} {low:g}"
        else:
            need = f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
        raise ParameterError(f"{name} must be {need}, got {value!r}")
    return v


def check_positive(name: str, value: object, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (``>= 0`` with ``allow_zero``); returns it as a float."""
    return check_number(name, value, low=0.0, low_open=not allow_zero)


def check_bool(name: str, value: object) -> bool:
    """``True`` or ``False`` (numpy booleans accepted)."""
    if isinstance(value, bool):
        return value
    if type(value).__name__ == "bool_":
        return bool(value)
    raise ParameterError(f"{name} must be true or false, got {value!r}")
