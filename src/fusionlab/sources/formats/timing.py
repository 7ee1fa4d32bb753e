"""Timing checks shared by every replay reader: gaps, non-uniform intervals, lying rates.

A recorded file states its timing in one of three ways, and :func:`check_timing`
handles all three:

``time``
    Time stamps, seconds (a CSV time column). The rate is estimated from them: the
    mean of the *regular* intervals, those within a factor :data:`GAP_FACTOR` of the
    median interval. An interval longer than ``GAP_FACTOR`` median intervals is a
    gap (samples are missing there); a regular interval further than
    :data:`JITTER_TOLERANCE` from the nominal one, or an interval shorter than
    ``median / GAP_FACTOR``, makes the stamps non-uniform. Time stamps that do not
    increase strictly are an error.
``counter``
    A sample counter (Xsens ``PacketCounter``/``Counter``, 16 bit) and a declared
    rate. The counter is unwrapped (an increment is taken modulo the counter's
    range, so 65535 → 0 is one sample), a jump of ``k > 1`` is a gap of ``k - 1``
    missing samples, a repeated value is an error (a duplicated sample). The time
    stamps are ``unwrapped_counter / rate``, so a gap shows in them as a long
    interval. An optional device ``clock`` (seconds, e.g. Xsens ``SampleTimeFine``
    / 10 000) checks the declared rate and the uniformity of the sampling.
``rate``
    Only a declared rate (BROAD files, a CSV without a time column): time stamps
    ``k / rate``; nothing can be checked (``checked`` is ``False`` in the report).

When a file or a parameter declares a rate and the samples' own timing gives
another one, more than :data:`RATE_TOLERANCE` apart, the report says so under
``rate_mismatch`` and a :class:`ReplayTimingWarning` names the file. Gaps and
non-uniform timing are reported the same way. Nothing is resampled, interpolated
or dropped here: the samples stay as they were read.

The report is a JSON-able dict (it goes into ``Recording.meta["timing"]``). Its
keys: ``source`` (``"time"``, ``"counter"`` or ``"rate"``), ``checked``,
``n_samples``, ``rate`` (Hz, the rate the recording gets), ``rate_declared`` and
``rate_origin`` (what declared it, or ``None``), ``rate_estimated`` (from the
samples' own timing, or ``None``), ``n_gaps``, ``missing_samples`` (total),
``gaps`` (the first :data:`MAX_LISTED_GAPS`: ``sample`` — 0-based index of the
sample after the gap —, ``line`` when known, ``time``, ``dt``,
``missing_samples``), ``non_uniform``, ``first_irregular`` (``sample`` and
``line`` of the first off-nominal interval, or ``None``), ``rate_mismatch``
(``None`` or ``declared``, ``origin``, ``estimated``, ``relative_difference``),
``resampled`` (always ``False``); with time stamps also ``dt_nominal``, ``dt_min``,
``dt_max``, ``max_jitter`` (largest deviation of a regular interval from the
nominal one, as a fraction of it), ``n_short_intervals``; with a counter also
``counter_modulus``, ``counter_wraps``, ``first_counter`` and, with a clock,
``clock`` (``rate_estimated``, ``max_jitter``, ``n_irregular``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import InputDataError

__all__ = [
    "GAP_FACTOR",
    "JITTER_TOLERANCE",
    "MAX_LISTED_GAPS",
    "RATE_TOLERANCE",
    "ReplayTimingWarning",
    "TimingResult",
    "check_timing",
    "compare_rates",
    "unwrap_counter",
]

#: An interval longer than this many nominal (median) intervals is a gap.
GAP_FACTOR = 1.5
#: A regular interval further than this fraction from the nominal one is jitter.
JITTER_TOLERANCE = 0.1
#: A declared rate further than this fraction from the measured one is reported.
RATE_TOLERANCE = 0.01
#: At most this many gaps are itemised in the report.
MAX_LISTED_GAPS = 50


class ReplayTimingWarning(UserWarning):
    """A replayed file whose timing has gaps, non-uniform intervals or a wrong declared rate."""


@dataclass(frozen=True)
class TimingResult:
    """What :func:`check_timing` found.

    Attributes
    ----------
    time:
        (N,) seconds, strictly increasing: the file's time stamps, or the
        unwrapped counter divided by the rate, or ``arange(N) / rate``.
    rate:
        Hz, the recording's nominal rate (estimated from time stamps; declared
        otherwise).
    report:
        JSON-able report (see the module docstring), for ``meta["timing"]``.
    counter:
        (N,) int64 unwrapped sample counter starting at 0 (counter mode), else ``None``.
    """

    time: NDArray[np.float64]
    rate: float
    report: dict[str, Any]
    counter: NDArray[np.int64] | None = None


def _position(i: int, lines: Sequence[int] | None) -> dict[str, int]:
    out = {"sample": int(i)}
    if lines is not None:
        out["line"] = int(lines[i])
    return out


def _at(i: int, lines: Sequence[int] | None) -> str:
    return f"line {lines[i]}" if lines is not None else f"sample {i}"


def compare_rates(
    declared: float,
    origin: str,
    measured: float,
    measured_from: str,
    where: str,
    *,
    warn: bool = True,
) -> dict[str, Any] | None:
    """Compare a declared rate with a measured (or otherwise given) one.

    Parameters
    ----------
    declared, measured:
        Rates, Hz.
    origin, measured_from:
        What each rate comes from, for the message (``"header line 3"``,
        ``"the time stamps"``, ``"the rate parameter"``).
    where:
        The file, named in the warning.
    warn:
        Emit a :class:`ReplayTimingWarning` on a mismatch.

    Returns
    -------
    ``None`` if the two agree within :data:`RATE_TOLERANCE`, else a dict with
    ``declared``, ``origin``, ``estimated``, ``estimated_from`` and
    ``relative_difference`` (``measured / declared - 1``).
    """
    rel = measured / declared - 1.0
    if abs(rel) <= RATE_TOLERANCE:
        return None
    if warn:
        warnings.warn(
            f"{where}: the rate declared by {origin} ({declared:.6g} Hz) disagrees with "
            f"{measured_from} ({measured:.6g} Hz, {100 * rel:+.2f}%)",
            ReplayTimingWarning,
            stacklevel=3,
        )
    return {
        "declared": float(declared),
        "origin": origin,
        "estimated": float(measured),
        "estimated_from": measured_from,
        "relative_difference": float(rel),
    }


def unwrap_counter(
    counter: ArrayLike,
    modulus: int,
    where: str,
    lines: Sequence[int] | None = None,
    what: str = "sample counter",
) -> tuple[NDArray[np.int64], int]:
    """Unwrap a wrapping counter into increments from its first value.

    Parameters
    ----------
    counter:
        (N,) integer values in ``0 .. modulus - 1``.
    modulus:
        The counter's range (65536 for a 16-bit counter).
    where, lines, what:
        For error messages: the file, the line of each sample, the counter's name.

    Returns
    -------
    (unwrapped, wraps):
        (N,) int64 with ``unwrapped[0] == 0`` and each increment taken modulo
        ``modulus`` (so every step is ``1 .. modulus - 1``), and the number of wraps.

    Raises
    ------
    InputDataError
        If a value is not an integer in range, or repeats the previous one.
    """
    c = np.asarray(counter, dtype=float)
    bad = ~np.isfinite(c) | (c != np.round(c)) | (c < 0) | (c >= modulus)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputDataError(
            f"{_at(i, lines)}: {what} {c[i]!r} is not an integer in 0..{modulus - 1}",
            where=where,
        )
    ci = c.astype(np.int64)
    raw = np.diff(ci)
    step = np.mod(raw, modulus)
    if np.any(step == 0):
        i = int(np.argmax(step == 0)) + 1
        raise InputDataError(
            f"{_at(i, lines)}: {what} {int(ci[i])} repeats the previous sample's "
            "(a duplicated sample)",
            where=where,
        )
    unwrapped = np.concatenate([[0], np.cumsum(step)]).astype(np.int64)
    return unwrapped, int(np.count_nonzero(raw < 0))


def _warn_gaps(
    where: str,
    gaps: NDArray[np.intp],
    dt: NDArray[np.float64],
    dt_nominal: float,
    lines: Sequence[int] | None,
    missing: int,
) -> None:
    worst = int(gaps[np.argmax(dt[gaps])])
    warnings.warn(
        f"{where}: {gaps.size} gap(s) in the sampling, {missing} missing sample(s) "
        f"(longest {dt[worst]:.6g} s before {_at(worst + 1, lines)}, nominal interval "
        f"{dt_nominal:.6g} s); samples are not interpolated",
        ReplayTimingWarning,
        stacklevel=3,
    )


def check_timing(
    where: str,
    *,
    n: int,
    time: ArrayLike | None = None,
    counter: ArrayLike | None = None,
    counter_modulus: int = 65536,
    clock: ArrayLike | None = None,
    declared_rate: float | None = None,
    rate_origin: str | None = None,
    lines: Sequence[int] | None = None,
    warn: bool = True,
) -> TimingResult:
    """Check a file's timing and build its time axis (see the module docstring).

    Parameters
    ----------
    where:
        The file, named in messages.
    n:
        Number of samples.
    time:
        (n,) time stamps, seconds (time mode).
    counter:
        (n,) sample counter values (counter mode; needs ``declared_rate``).
    counter_modulus:
        Range of the counter (default 65536, a 16-bit counter).
    clock:
        (n,) device clock, seconds, unwrapped (counter mode only, optional): checks
        the declared rate and the uniformity.
    declared_rate:
        Hz, the rate a file header or parameter declares. Required without
        ``time``; with ``time`` it is compared with the estimated rate.
    rate_origin:
        What declared the rate (``"header line 2 ('// Update Rate: 100.0Hz')"``).
    lines:
        (n,) 1-based file line of each sample, for messages and the report.
    warn:
        Emit :class:`ReplayTimingWarning` for gaps, non-uniform timing and a rate
        mismatch.

    Returns
    -------
    TimingResult

    Raises
    ------
    InputDataError
        Time stamps that do not increase strictly, too few samples to estimate a
        rate, a duplicated counter value, or no rate at all.
    """
    if time is not None and counter is not None:
        raise ValueError("give time or counter, not both")
    if lines is not None and len(lines) != n:
        raise ValueError("lines must have one entry per sample")
    origin = rate_origin or "the declared rate"
    if declared_rate is not None and not (math.isfinite(declared_rate) and declared_rate > 0):
        raise InputDataError(
            f"{origin}: rate {declared_rate!r} is not a positive number of Hz", where=where
        )
    report: dict[str, Any] = {
        "source": "rate",
        "checked": False,
        "n_samples": int(n),
        "rate": None,
        "rate_declared": None if declared_rate is None else float(declared_rate),
        "rate_origin": None if declared_rate is None else origin,
        "rate_estimated": None,
        "n_gaps": None,
        "missing_samples": None,
        "gaps": [],
        "non_uniform": None,
        "first_irregular": None,
        "rate_mismatch": None,
        "resampled": False,
    }
    if time is not None:
        return _check_time(
            where, np.asarray(time, dtype=float), declared_rate, origin, lines, warn, report
        )
    if declared_rate is None:
        raise InputDataError(
            "no sample rate: the file declares none and has no time stamps",
            where=where,
            hint="set the rate parameter",
        )
    rate = float(declared_rate)
    if counter is None:
        report["rate"] = rate
        return TimingResult(time=np.arange(n) / rate, rate=rate, report=report)
    return _check_counter(where, counter, counter_modulus, clock, rate, origin, lines, warn, report)


def _check_time(
    where: str,
    t: NDArray[np.float64],
    declared: float | None,
    origin: str,
    lines: Sequence[int] | None,
    warn: bool,
    report: dict[str, Any],
) -> TimingResult:
    if len(t) < 2:
        raise InputDataError(
            "need at least 2 samples to estimate the rate from time stamps", where=where
        )
    if not np.all(np.isfinite(t)):
        i = int(np.argmax(~np.isfinite(t)))
        raise InputDataError(f"{_at(i, lines)}: time stamp {t[i]!r} is not finite", where=where)
    dt = np.diff(t)
    if not np.all(dt > 0):
        i = int(np.argmax(~(dt > 0)))
        raise InputDataError(
            f"{_at(i + 1, lines)}: time {t[i + 1]!r} s is not after the previous "
            f"sample's {t[i]!r} s (time stamps must increase strictly)",
            where=where,
        )
    dt_median = float(np.median(dt))
    regular = (dt >= dt_median / GAP_FACTOR) & (dt <= GAP_FACTOR * dt_median)
    dt_nominal = float(np.mean(dt[regular]))
    rate = 1.0 / dt_nominal
    deviation = np.abs(dt - dt_nominal) / dt_nominal
    jitter = float(np.max(deviation[regular]))
    gaps = np.flatnonzero(dt > GAP_FACTOR * dt_median)
    short = np.flatnonzero(dt < dt_median / GAP_FACTOR)
    irregular = np.flatnonzero(
        (regular & (deviation > JITTER_TOLERANCE)) | (dt < dt_median / GAP_FACTOR)
    )
    non_uniform = bool(irregular.size)
    missing = [max(int(np.rint(dt[i] / dt_nominal)) - 1, 1) for i in gaps]
    report.update(
        source="time",
        checked=True,
        rate=rate,
        rate_estimated=rate,
        dt_nominal=dt_nominal,
        dt_min=float(dt.min()),
        dt_max=float(dt.max()),
        max_jitter=jitter,
        non_uniform=non_uniform,
        n_short_intervals=int(short.size),
        n_gaps=int(gaps.size),
        missing_samples=int(sum(missing)),
        gaps=[
            {
                **_position(i + 1, lines),
                "time": float(t[i + 1]),
                "dt": float(dt[i]),
                "missing_samples": m,
            }
            for i, m in zip(gaps[:MAX_LISTED_GAPS], missing, strict=False)
        ],
        first_irregular=_position(int(irregular[0]) + 1, lines) if non_uniform else None,
    )
    if gaps.size and warn:
        _warn_gaps(where, gaps, dt, dt_nominal, lines, int(sum(missing)))
    if non_uniform and warn:
        warnings.warn(
            f"{where}: non-uniform time stamps (intervals {dt.min():.6g}..{dt.max():.6g} s, "
            f"largest deviation {100 * jitter:.1f}% of the nominal {dt_nominal:.6g} s, "
            f"{short.size} short interval(s), first at {_at(int(irregular[0]) + 1, lines)}); "
            f"the estimated rate is {rate:.6g} Hz",
            ReplayTimingWarning,
            stacklevel=3,
        )
    if declared is not None:
        report["rate_mismatch"] = compare_rates(
            declared, origin, rate, "the time stamps", where, warn=warn
        )
    return TimingResult(time=t, rate=rate, report=report)


def _check_counter(
    where: str,
    counter: ArrayLike,
    modulus: int,
    clock: ArrayLike | None,
    rate: float,
    origin: str,
    lines: Sequence[int] | None,
    warn: bool,
    report: dict[str, Any],
) -> TimingResult:
    c = np.asarray(counter, dtype=float)
    unwrapped, wraps = unwrap_counter(c, modulus, where, lines)
    step = np.diff(unwrapped)
    time = unwrapped / rate
    dt = step / rate
    gaps = np.flatnonzero(step > 1)
    missing = step[gaps] - 1
    report.update(
        source="counter",
        checked=True,
        rate=rate,
        counter_modulus=int(modulus),
        counter_wraps=wraps,
        first_counter=int(c[0]) if len(c) else None,
        n_gaps=int(gaps.size),
        missing_samples=int(missing.sum()),
        gaps=[
            {
                **_position(i + 1, lines),
                "time": float(time[i + 1]),
                "dt": float(dt[i]),
                "missing_samples": int(m),
            }
            for i, m in zip(gaps[:MAX_LISTED_GAPS], missing, strict=False)
        ],
        non_uniform=False,
    )
    if gaps.size and warn:
        _warn_gaps(where, gaps, dt, 1.0 / rate, lines, int(missing.sum()))
    if clock is not None and len(c) >= 2:
        k = np.asarray(clock, dtype=float)
        span = float(k[-1] - k[0])
        if not (np.all(np.isfinite(k)) and span > 0):
            raise InputDataError("the device clock does not advance over the file", where=where)
        estimated = float(unwrapped[-1]) / span
        per_sample = np.diff(k) / step  # s per counter step
        deviation = np.abs(per_sample * estimated - 1.0)
        irregular = np.flatnonzero(deviation > JITTER_TOLERANCE)
        report["rate_estimated"] = estimated
        report["clock"] = {
            "rate_estimated": estimated,
            "max_jitter": float(deviation.max()),
            "n_irregular": int(irregular.size),
        }
        if irregular.size:
            report["non_uniform"] = True
            report["first_irregular"] = _position(int(irregular[0]) + 1, lines)
            if warn:
                warnings.warn(
                    f"{where}: non-uniform sampling: the device clock's interval deviates up "
                    f"to {100 * deviation.max():.1f}% from the nominal one "
                    f"({irregular.size} interval(s), first at "
                    f"{_at(int(irregular[0]) + 1, lines)}); time stamps follow the counter",
                    ReplayTimingWarning,
                    stacklevel=3,
                )
        report["rate_mismatch"] = compare_rates(
            rate, origin, estimated, "the device clock", where, warn=warn
        )
    return TimingResult(time=time, rate=rate, report=report, counter=unwrapped)
