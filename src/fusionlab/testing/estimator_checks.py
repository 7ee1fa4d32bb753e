"""Conformance checks for :class:`~fusionlab.estimators.Estimator` implementations.

Each ``check_xxx(estimator_factory)`` is a plain function: it builds fresh
estimators by calling ``estimator_factory()`` (a zero-argument callable such as a
class or a ``functools.partial``; each call must return a new, independent
estimator), runs them on the exact synthetic signals of
:mod:`fusionlab.testing.signals`, and raises :class:`AssertionError` with a message
naming the estimator (its ``repr``), the check and the measured number. Exceptions
the estimator raises where it should not are turned into an ``AssertionError`` of
the check too.

Which checks apply follows the estimator's :class:`EstimatorTags`, read by
:func:`get_tags`: ``online`` (offline estimators skip every online path),
``uses_magnetometer`` (the 9D north check), ``requires_magnetometer``,
``corrects_inclination`` (an estimator that never pulls its inclination towards
the accelerometer, such as strapdown integration, skips the convergence from a
wrong start) and the tolerances. An estimator declares its tags with a
``conformance_tags`` attribute (a mapping, class-level or per instance); built-in
classes that cannot carry one are described in :data:`KNOWN_TAGS`.

Run every applicable check with :func:`check_estimator` (one error listing all
failures, or a :class:`ConformanceReport`), or generate one pytest test per check
with :func:`parametrize_with_checks`::

    from fusionlab.testing import parametrize_with_checks

    @parametrize_with_checks({"my-filter": MyFilter})
    def test_conformance(estimator_factory, check):
        check(estimator_factory)

Test ids read ``my-filter-check_level_at_rest``. A check an estimator genuinely
fails is declared with its measured reason, ``expected_failures={"my-filter":
{"check_rotation_sign": "yaw is held in 6D: 90° error about z"}}``, and becomes a
strict ``xfail`` (it must keep failing, with an ``AssertionError``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from .. import quaternion as quat
from ..analysis.metrics import inclination_error, total_angle_error
from ..estimators.base import Estimator
from . import signals as sig

EstimatorFactory = Callable[[], Estimator]

#: Sample rate of every check signal, Hz.
RATE = 25.0


# -- tags -----------------------------------------------------------------------------


@dataclass(frozen=True)
class EstimatorTags:
    """What the checks may expect of an estimator.

    Attributes
    ----------
    online:
        Has a per-sample ``reset``/``update`` path (``Estimator.online``).
    requires_magnetometer:
        Cannot run without magnetometer samples.
    uses_magnetometer:
        Uses magnetometer samples (9D); the checks then pass them.
    corrects_inclination:
        Pulls its inclination towards the accelerometer's over time. False for
        pure gyro integration, which keeps a wrong start for ever.
    inclination_tolerance_deg:
        Largest inclination error, degrees, accepted after ``settle_time``.
    settle_time:
        Seconds at rest before the inclination is judged.
    rotation_tolerance_deg:
        Largest total angle error, degrees, at the end of a 90° turn.
    heading_tolerance_deg:
        Largest yaw error, degrees, in the 9D north check.
    heading_settle_time:
        Seconds at rest before the 9D heading is judged (from a 90° wrong yaw).
    batch_tolerance:
        Largest component difference between batch and online output.
    """

    online: bool = True
    requires_magnetometer: bool = False
    uses_magnetometer: bool = False
    corrects_inclination: bool = True
    inclination_tolerance_deg: float = 2.0
    settle_time: float = 10.0
    rotation_tolerance_deg: float = 3.0
    heading_tolerance_deg: float = 5.0
    heading_settle_time: float = 40.0
    batch_tolerance: float = 1e-9


_TAG_NAMES = {f.name for f in fields(EstimatorTags)}

#: Tags of built-in estimators that do not declare ``conformance_tags`` themselves,
#: keyed by ``"module:Class"``. Each entry states a measured property, and
#: ``tests/test_conformance.py`` checks that it still holds.
KNOWN_TAGS: dict[str, dict[str, Any]] = {
    # gyro integration: the accelerometer only sets the first sample's inclination
    # (q0=None); a wrong start stays wrong (15.0° after 10 s, measured).
    "fusionlab.estimators.strapdown:Strapdown": {"corrects_inclination": False},
    # k_I = 0.3 makes the 9D heading loop ring with a period of about 40 s: from a
    # 90° wrong yaw it overshoots to 128° at 20 s, is 5.2° off at 60 s, within
    # 2.3° from 70 s and 1.8° off at 80 s (measured at 25 Hz).
    "fusionlab.estimators.ahrs_filters:AhrsMahony": {"heading_settle_time": 80.0},
}


def _class_key(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def get_tags(estimator: Estimator) -> EstimatorTags:
    """The :class:`EstimatorTags` of an estimator instance.

    Defaults come from ``online``, ``requires_magnetometer`` and
    ``uses_magnetometer``; then :data:`KNOWN_TAGS` for its class (or a base class);
    then the estimator's own ``conformance_tags`` mapping, which wins.
    """
    values: dict[str, Any] = {
        "online": bool(getattr(estimator, "online", True)),
        "requires_magnetometer": bool(getattr(estimator, "requires_magnetometer", False)),
        "uses_magnetometer": bool(getattr(estimator, "uses_magnetometer", False)),
    }
    for klass in reversed(type(estimator).__mro__):
        values.update(KNOWN_TAGS.get(_class_key(klass), {}))
    own = getattr(estimator, "conformance_tags", None)
    if own:
        values.update(dict(own))
    unknown = set(values) - _TAG_NAMES
    if unknown:
        raise ValueError(
            f"{type(estimator).__name__}: unknown conformance tag(s) {sorted(unknown)}; "
            f"known: {sorted(_TAG_NAMES)}"
        )
    tags = EstimatorTags(**values)
    if tags.requires_magnetometer and not tags.uses_magnetometer:
        tags = replace(tags, uses_magnetometer=True)
    return tags


# -- helpers --------------------------------------------------------------------------


def _make(factory: EstimatorFactory) -> Estimator:
    est = factory()
    if not isinstance(est, Estimator):
        raise TypeError(f"the factory returned {type(est).__name__}, not an Estimator")
    return est


def _fail(est: Estimator, check: str, message: str) -> AssertionError:
    return AssertionError(f"{est!r}: {check}: {message}")


def _mag(tags: EstimatorTags) -> bool:
    return tags.uses_magnetometer or tags.requires_magnetometer


def _batch(
    est: Estimator, check: str, s: sig.Signal, q0: Any, with_mag: bool, what: str = ""
) -> np.ndarray:
    g, a, m = s.inputs(with_mag)
    try:
        return np.asarray(est.estimate(g, a, m, rate=s.rate, q0=q0))
    except Exception as exc:  # noqa: BLE001 - reported as the check's failure
        raise _fail(est, check, f"estimate() raised {type(exc).__name__}: {exc} on {what or s.name}") from exc


def _online(
    est: Estimator, check: str, s: sig.Signal, q0: Any, with_mag: bool
) -> np.ndarray:
    g, a, m = s.inputs(with_mag)
    out = np.empty((s.n_samples, 4))
    try:
        est.reset(s.rate, q0)
        for k in range(s.n_samples):
            out[k] = est.update(g[k], a[k], None if m is None else m[k])
    except Exception as exc:  # noqa: BLE001
        raise _fail(est, check, f"online update raised {type(exc).__name__}: {exc} on {s.name}") from exc
    return out


def _deg(x: Any) -> float:
    return float(np.degrees(x))


# -- the checks -----------------------------------------------------------------------


def check_output_format(estimator_factory: EstimatorFactory) -> None:
    """Output is (N, 4) float64, finite, unit norm and w-first (identity in, w ≈ ±1)."""
    name = "check_output_format"
    est = _make(estimator_factory)
    tags = get_tags(est)
    s = sig.level_at_rest(duration=2.0, rate=RATE)
    runs = {"batch, q0=identity": _batch(est, name, s, quat.IDENTITY, _mag(tags)),
            "batch, q0=None": _batch(est, name, s, None, _mag(tags))}
    if tags.online:
        runs["online, q0=identity"] = _online(est, name, s, quat.IDENTITY, _mag(tags))
    for label, q in runs.items():
        if q.shape != (s.n_samples, 4):
            raise _fail(est, name, f"{label}: output shape {q.shape}, expected ({s.n_samples}, 4)")
        if q.dtype != np.float64:
            raise _fail(est, name, f"{label}: output dtype {q.dtype}, expected float64")
        if not np.all(np.isfinite(q)):
            bad = int(np.argmax(~np.all(np.isfinite(q), axis=1)))
            raise _fail(est, name, f"{label}: non-finite output at sample {bad}")
        dev = float(np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)))
        if dev > 1e-6:
            raise _fail(est, name, f"{label}: quaternion norm deviates from 1 by {dev:.3g} (limit 1e-6)")
        w_min = float(np.min(np.abs(q[:, 0])))
        limit = math.cos(math.radians(tags.inclination_tolerance_deg) / 2)
        if w_min < limit:
            raise _fail(
                est, name,
                f"{label}: identity input (level, yaw 0, at rest) gave |w| = {w_min:.4f} "
                f"(limit {limit:.4f}); is the output w-first (w, x, y, z)?",
            )
    if tags.online:
        est.reset(RATE, quat.IDENTITY)
        g, a, m = s.inputs(_mag(tags))
        q = est.update(g[0], a[0], None if m is None else m[0])
        q = np.asarray(q)
        if q.shape != (4,) or q.dtype != np.float64:
            raise _fail(est, name, f"update() returned shape {q.shape} dtype {q.dtype}, expected (4,) float64")


def check_level_at_rest(estimator_factory: EstimatorFactory) -> None:
    """A level sensor at rest ends level: started from the truth, and (if the estimator
    corrects its inclination) from a 15° wrong inclination."""
    name = "check_level_at_rest"
    est = _make(estimator_factory)
    tags = get_tags(est)
    s = sig.level_at_rest(duration=tags.settle_time, rate=RATE)
    starts = {"started from the truth": s.truth[0]}
    if tags.corrects_inclination:
        starts["started 15° off"] = sig.tilted(s.truth[0], 15.0)
    for label, q0 in starts.items():
        q = _batch(est, name, s, q0, _mag(tags))
        err = _deg(inclination_error(q[-1:], s.truth[-1:])[0])
        if not err <= tags.inclination_tolerance_deg:
            raise _fail(
                est, name,
                f"{s.name}, {label}: inclination error {err:.2f}° after {tags.settle_time:g} s "
                f"(limit {tags.inclination_tolerance_deg:g}°)",
            )


def check_rotation_sign(estimator_factory: EstimatorFactory) -> None:
    """+90° in 2 s about each sensor axis, started from the truth, ends within tolerance."""
    name = "check_rotation_sign"
    est = _make(estimator_factory)
    tags = get_tags(est)
    for axis in range(3):
        s = sig.constant_rotation(np.eye(3)[axis], 90.0, duration=2.0, rate=RATE)
        q = _batch(est, name, s, s.truth[0], _mag(tags))
        err = _deg(total_angle_error(q[-1:], s.truth[-1:])[0])
        if not err <= tags.rotation_tolerance_deg:
            raise _fail(
                est, name,
                f"{s.name}: final orientation {err:.2f}° from the truth "
                f"(limit {tags.rotation_tolerance_deg:g}°)",
            )


def check_gravity_sign(estimator_factory: EstimatorFactory) -> None:
    """At rest upside down (acc = −g on z) is estimated upside down; level is not.

    Both from the estimator's own initialisation (``q0=None``) and, if it corrects
    its inclination, from 15° off the truth.
    """
    name = "check_gravity_sign"
    est = _make(estimator_factory)
    tags = get_tags(est)
    for s in (sig.upside_down_at_rest(duration=tags.settle_time, rate=RATE),
              sig.level_at_rest(duration=tags.settle_time, rate=RATE)):
        starts: dict[str, Any] = {"q0=None": None}
        if tags.corrects_inclination:
            starts["started 15° off"] = sig.tilted(s.truth[0], 15.0)
        for label, q0 in starts.items():
            q = _batch(est, name, s, q0, _mag(tags))
            err = _deg(inclination_error(q[-1:], s.truth[-1:])[0])
            if not err <= tags.inclination_tolerance_deg:
                raise _fail(
                    est, name,
                    f"{s.name} (acc z = {s.acc[0, 2]:+.2f} m/s²), {label}: inclination error "
                    f"{err:.2f}° after {tags.settle_time:g} s (limit "
                    f"{tags.inclination_tolerance_deg:g}°)",
                )


def check_north_on_y(estimator_factory: EstimatorFactory) -> None:
    """9D: a level sensor with x pointing north (yaw +90° in ENU) is estimated at yaw +90°,
    from its own initialisation and from yaw 0."""
    name = "check_north_on_y"
    est = _make(estimator_factory)
    tags = get_tags(est)
    s = sig.level_at_rest(duration=tags.heading_settle_time, rate=RATE, yaw_deg=90.0)
    for label, q0 in (("q0=None", None), ("started from yaw 0", quat.IDENTITY)):
        q = _batch(est, name, s, q0, True)
        yaw = _deg(quat.to_euler_zyx(q[-1])[2])
        err = abs((yaw - 90.0 + 180.0) % 360.0 - 180.0)
        if not err <= tags.heading_tolerance_deg:
            raise _fail(
                est, name,
                f"{s.name} (x axis north, ENU yaw +90°), {label}: yaw {yaw:+.1f}° after "
                f"{tags.heading_settle_time:g} s, {err:.1f}° off (limit "
                f"{tags.heading_tolerance_deg:g}°); north must be +y",
            )


def _rich_signal() -> sig.Signal:
    return sig.add_noise(sig.wobble(duration=4.0, rate=RATE, seed=3), seed=7)


def check_batch_equals_online(estimator_factory: EstimatorFactory) -> None:
    """``estimate`` equals ``reset`` + ``update`` per sample (fresh estimators)."""
    name = "check_batch_equals_online"
    s = _rich_signal()
    est = _make(estimator_factory)
    tags = get_tags(est)
    for label, q0 in (("q0=truth", s.truth[0]), ("q0=None", None)):
        qb = _batch(_make(estimator_factory), name, s, q0, _mag(tags))
        qo = _online(_make(estimator_factory), name, s, q0, _mag(tags))
        if qb.shape != qo.shape:
            raise _fail(est, name, f"{label}: batch shape {qb.shape} != online shape {qo.shape}")
        diff = np.abs(qb - qo)
        worst = float(np.max(diff)) if diff.size else 0.0
        if not worst <= tags.batch_tolerance:
            k = int(np.argmax(np.max(diff, axis=1)))
            raise _fail(
                est, name,
                f"{s.name}, {label}: batch and online differ by {worst:.3g} at sample {k} "
                f"(limit {tags.batch_tolerance:g})",
            )


def check_reset_reproducible(estimator_factory: EstimatorFactory) -> None:
    """Reusing one estimator: two batch runs, and two online runs, are bit-identical."""
    name = "check_reset_reproducible"
    s = _rich_signal()
    est = _make(estimator_factory)
    tags = get_tags(est)
    first = _batch(est, name, s, None, _mag(tags))
    second = _batch(est, name, s, None, _mag(tags))
    if not np.array_equal(first, second):
        k = int(np.argmax(np.any(first != second, axis=1)))
        raise _fail(
            est, name,
            f"two estimate() runs on {s.name} differ from sample {k} by up to "
            f"{float(np.max(np.abs(first - second))):.3g}; estimate/reset must rebuild all state",
        )
    if tags.online:
        first = _online(est, name, s, None, _mag(tags))
        second = _online(est, name, s, None, _mag(tags))
        if not np.array_equal(first, second):
            k = int(np.argmax(np.any(first != second, axis=1)))
            raise _fail(
                est, name,
                f"two reset()+update() runs on {s.name} differ from sample {k} by up to "
                f"{float(np.max(np.abs(first - second))):.3g}; reset must rebuild all state",
            )


def _expect_error(est: Estimator, name: str, what: str, call: Callable[[], Any]) -> None:
    try:
        call()
    except ValueError as exc:  # InputDataError is a ValueError
        if not str(exc).strip():
            raise _fail(est, name, f"{what}: raised {type(exc).__name__} without a message") from exc
        return
    except Exception as exc:  # noqa: BLE001
        raise _fail(
            est, name, f"{what}: raised {type(exc).__name__}: {exc}; expected InputDataError/ValueError"
        ) from exc
    raise _fail(est, name, f"{what}: accepted silently; expected InputDataError/ValueError")


def check_invalid_input(estimator_factory: EstimatorFactory) -> None:
    """NaN samples, wrong shapes, mismatched lengths and a missing required magnetometer
    raise ``InputDataError`` (or ``ValueError``) with a message."""
    name = "check_invalid_input"
    est = _make(estimator_factory)
    tags = get_tags(est)
    s = sig.wobble(duration=1.0, rate=RATE, seed=1)
    use_mag = _mag(tags)

    def batch(**change: Any) -> Callable[[], Any]:
        g, a, m = s.inputs(use_mag)
        args = {"gyr": g, "acc": a, "mag": m}
        args.update(change)
        return lambda: est.estimate(args["gyr"], args["acc"], args["mag"], rate=s.rate, q0=None)

    def nan_in(arr: np.ndarray) -> np.ndarray:
        out = arr.copy()
        out[s.n_samples // 2, 1] = np.nan
        return out

    cases: list[tuple[str, Callable[[], Any]]] = [
        ("NaN in gyr", batch(gyr=nan_in(s.gyr))),
        ("NaN in acc", batch(acc=nan_in(s.acc))),
        ("gyr of shape (N, 2)", batch(gyr=s.gyr[:, :2].copy())),
        ("acc of shape (N, 2)", batch(acc=s.acc[:, :2].copy())),
        ("gyr of shape (3,)", batch(gyr=s.gyr[0].copy())),
        ("acc one sample shorter than gyr", batch(acc=s.acc[:-1].copy())),
    ]
    if use_mag:
        cases += [
            ("NaN in mag", batch(mag=nan_in(s.mag))),
            ("mag one sample shorter than gyr", batch(mag=s.mag[:-1].copy())),
        ]
    if tags.requires_magnetometer:
        cases.append(("missing required magnetometer (mag=None)", batch(mag=None)))
    for what, call in cases:
        _expect_error(est, name, f"estimate() with {what}", call)

    if tags.online:
        m0 = s.mag[0].copy() if use_mag else None

        def online(g: Any, a: Any, m: Any) -> Callable[[], Any]:
            def run() -> None:
                est.reset(s.rate, None)
                est.update(s.gyr[0].copy(), s.acc[0].copy(), m0)
                est.update(g, a, m)
            return run

        bad_g = s.gyr[1].copy()
        bad_g[0] = np.nan
        bad_a = s.acc[1].copy()
        bad_a[2] = np.nan
        ocases = [
            ("NaN in gyr", online(bad_g, s.acc[1].copy(), m0)),
            ("NaN in acc", online(s.gyr[1].copy(), bad_a, m0)),
            ("gyr of shape (2,)", online(s.gyr[1, :2].copy(), s.acc[1].copy(), m0)),
            ("acc of shape (1, 3)", online(s.gyr[1].copy(), s.acc[1:2].copy(), m0)),
        ]
        if use_mag:
            bad_m = s.mag[1].copy()
            bad_m[1] = np.nan
            ocases.append(("NaN in mag", online(s.gyr[1].copy(), s.acc[1].copy(), bad_m)))
        if tags.requires_magnetometer:
            ocases.append(("missing required magnetometer", online(s.gyr[1].copy(), s.acc[1].copy(), None)))
        for what, call in ocases:
            _expect_error(est, name, f"update() with {what}", call)


def check_inputs_not_mutated(estimator_factory: EstimatorFactory) -> None:
    """Inputs keep their values and flags, and read-only inputs are accepted."""
    name = "check_inputs_not_mutated"
    est = _make(estimator_factory)
    tags = get_tags(est)
    s = _rich_signal()
    use_mag = _mag(tags)
    g, a, m = s.inputs(use_mag)
    arrays = {"gyr": g, "acc": a} | ({"mag": m} if m is not None else {})
    before = {k: v.copy() for k, v in arrays.items()}

    def compare(path: str) -> None:
        for k, v in arrays.items():
            if not v.flags.writeable:
                raise _fail(est, name, f"{path} made the caller's {k} read-only")
            if not np.array_equal(v, before[k], equal_nan=True):
                n_changed = int(np.sum(v != before[k]))
                raise _fail(
                    est, name,
                    f"{path} modified the caller's {k}: {n_changed} values changed, up to "
                    f"{float(np.max(np.abs(v - before[k]))):.3g}",
                )

    try:
        est.estimate(g, a, m, rate=s.rate, q0=None)
    except Exception as exc:  # noqa: BLE001
        raise _fail(est, name, f"estimate() raised {type(exc).__name__}: {exc}") from exc
    compare("estimate()")
    if tags.online:
        try:
            est.reset(s.rate, None)
            for k in range(s.n_samples):
                est.update(g[k], a[k], None if m is None else m[k])
        except Exception as exc:  # noqa: BLE001
            raise _fail(est, name, f"update() raised {type(exc).__name__}: {exc}") from exc
        compare("update()")
    # read-only inputs (as a Recording hands them out) must be accepted
    ro = {k: v.copy() for k, v in before.items()}
    for v in ro.values():
        v.flags.writeable = False
    try:
        est.estimate(ro["gyr"], ro["acc"], ro.get("mag"), rate=s.rate, q0=None)
        if tags.online:
            est.reset(s.rate, None)
            for k in range(s.n_samples):
                est.update(ro["gyr"][k], ro["acc"][k], None if "mag" not in ro else ro["mag"][k])
    except Exception as exc:  # noqa: BLE001
        raise _fail(
            est, name, f"read-only inputs raised {type(exc).__name__}: {exc} (does it write to its input?)"
        ) from exc


#: Every estimator check, in the order they run.
ALL_CHECKS: tuple[Callable[[EstimatorFactory], None], ...] = (
    check_output_format,
    check_level_at_rest,
    check_rotation_sign,
    check_gravity_sign,
    check_north_on_y,
    check_batch_equals_online,
    check_reset_reproducible,
    check_invalid_input,
    check_inputs_not_mutated,
)
CHECK_NAMES: tuple[str, ...] = tuple(c.__name__ for c in ALL_CHECKS)


def applicable_checks(tags: EstimatorTags) -> list[Callable[[EstimatorFactory], None]]:
    """The checks that apply to an estimator with these tags."""
    out = []
    for check in ALL_CHECKS:
        if check is check_north_on_y and not tags.uses_magnetometer:
            continue
        if check is check_batch_equals_online and not tags.online:
            continue
        out.append(check)
    return out


# -- runners --------------------------------------------------------------------------


@dataclass(frozen=True)
class CheckResult:
    """One check's outcome: ``status`` is ``passed``, ``failed``, ``xfailed``
    (failed as declared), ``xpassed`` (declared to fail but passed: an error),
    ``skipped`` (asked) or ``not applicable`` (by the tags)."""

    check: str
    status: str
    message: str = ""


@dataclass
class ConformanceReport:
    """The results of :func:`check_estimator` for one estimator."""

    estimator: str
    results: list[CheckResult] = field(default_factory=list)

    @property
    def failures(self) -> list[CheckResult]:
        """Failed checks and expected failures that passed."""
        return [r for r in self.results if r.status in ("failed", "xpassed")]

    @property
    def ok(self) -> bool:
        return not self.failures

    def status(self, check: str) -> str:
        for r in self.results:
            if r.check == check:
                return r.status
        raise KeyError(check)

    def __str__(self) -> str:
        lines = [f"conformance of {self.estimator}:"]
        lines += [f"  {r.status:>14}  {r.check}" + (f": {r.message}" if r.message else "")
                  for r in self.results]
        return "\n".join(lines)


def _check_names(what: str, names: Iterable[str]) -> None:
    unknown = sorted(set(names) - set(CHECK_NAMES))
    if unknown:
        raise ValueError(f"{what} names unknown check(s) {unknown}; known: {', '.join(CHECK_NAMES)}")


def check_estimator(
    estimator_factory: EstimatorFactory,
    *,
    skip: Sequence[str] = (),
    expected_failures: Mapping[str, str] | None = None,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Run every applicable check on ``estimator_factory``.

    Parameters
    ----------
    estimator_factory:
        Zero-argument callable (or class) returning a fresh estimator.
    skip:
        Names of checks not to run.
    expected_failures:
        Check name → the measured reason it fails. Such a check must fail with an
        ``AssertionError``; if it passes, that is reported as a failure.
    raise_on_failure:
        Raise one ``AssertionError`` listing every failure (default), or just
        return the report.

    Returns
    -------
    The :class:`ConformanceReport`.
    """
    xfail = dict(expected_failures or {})
    _check_names("skip", skip)
    _check_names("expected_failures", xfail)
    est = _make(estimator_factory)
    tags = get_tags(est)
    applicable = set(applicable_checks(tags))
    stale = sorted(set(xfail) - {c.__name__ for c in applicable})
    if stale:
        raise ValueError(f"{est!r}: expected_failures declares checks that do not apply: {stale}")
    report = ConformanceReport(repr(est))
    for check in ALL_CHECKS:
        cname = check.__name__
        if cname in skip:
            report.results.append(CheckResult(cname, "skipped"))
            continue
        if check not in applicable:
            report.results.append(CheckResult(cname, "not applicable"))
            continue
        try:
            check(estimator_factory)
        except AssertionError as exc:
            status = "xfailed" if cname in xfail else "failed"
            report.results.append(CheckResult(cname, status, str(exc)))
        else:
            if cname in xfail:
                report.results.append(
                    CheckResult(cname, "xpassed", f"declared to fail ({xfail[cname]}) but passed")
                )
            else:
                report.results.append(CheckResult(cname, "passed"))
    if raise_on_failure and report.failures:
        listing = "\n".join(f"  {r.check}: {r.message}" for r in report.failures)
        raise AssertionError(f"{report.estimator} failed {len(report.failures)} check(s):\n{listing}")
    return report


def factory_label(factory: EstimatorFactory) -> str:
    """A readable label for a factory: the ``repr`` of the estimator it builds."""
    return repr(_make(factory))


def _normalise_factories(
    factories: Mapping[str, EstimatorFactory] | Iterable[EstimatorFactory | tuple[str, EstimatorFactory]],
) -> list[tuple[str, EstimatorFactory]]:
    if isinstance(factories, Mapping):
        return list(factories.items())
    out = []
    for item in factories:
        if isinstance(item, tuple):
            out.append((str(item[0]), item[1]))
        else:
            out.append((factory_label(item), item))
    return out


def _safe_id(label: str) -> str:
    return re.sub(r"\s+", "", label)


def parametrize_with_checks(
    factories: Mapping[str, EstimatorFactory] | Iterable[EstimatorFactory | tuple[str, EstimatorFactory]],
    *,
    expected_failures: Mapping[str, Mapping[str, str]] | None = None,
    skip: Mapping[str, Sequence[str]] | None = None,
) -> Any:
    """A ``pytest.mark.parametrize`` over ``(estimator_factory, check)`` pairs.

    Parameters
    ----------
    factories:
        ``{label: factory}``, or factories / ``(label, factory)`` pairs (a bare
        factory is labelled with the ``repr`` of its estimator).
    expected_failures:
        ``{label: {check name: measured reason}}``; each becomes
        ``pytest.mark.xfail(strict=True, raises=AssertionError, reason=...)``.
    skip:
        ``{label: [check names]}`` not to generate.

    Returns
    -------
    The decorator, for a test ``def test_x(estimator_factory, check): check(estimator_factory)``.
    Ids read ``{label}-{check name}``.
    """
    import pytest

    xfail = {k: dict(v) for k, v in (expected_failures or {}).items()}
    skips = {k: set(v) for k, v in (skip or {}).items()}
    pairs = _normalise_factories(factories)
    labels = {label for label, _ in pairs}
    for what, table in (("expected_failures", xfail), ("skip", skips)):
        for label, names in table.items():
            if label not in labels:
                raise ValueError(f"{what} names unknown estimator label {label!r}")
            _check_names(f"{what}[{label!r}]", names)
    params = []
    for label, factory in pairs:
        tags = get_tags(_make(factory))
        checks = applicable_checks(tags)
        stale = sorted(set(xfail.get(label, {})) - {c.__name__ for c in checks})
        if stale:
            raise ValueError(f"expected_failures[{label!r}] declares checks that do not apply: {stale}")
        for check in checks:
            cname = check.__name__
            if cname in skips.get(label, ()):
                continue
            marks = []
            if cname in xfail.get(label, {}):
                marks.append(
                    pytest.mark.xfail(strict=True, raises=AssertionError, reason=xfail[label][cname])
                )
            params.append(pytest.param(factory, check, marks=marks, id=f"{_safe_id(label)}-{cname}"))
    return pytest.mark.parametrize(("estimator_factory", "check"), params)
