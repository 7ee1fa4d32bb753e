"""Conformance checks for :class:`~fusionlab.constraints.Constraint` implementations.

Each ``check_constraint_xxx(constraint_factory)`` builds fresh methods by calling
``constraint_factory()`` (a zero-argument callable returning a new, independent
method), runs them on the exact chain signals of :mod:`fusionlab.testing.chain_signals`
— one per joint type the method acts on (its ``joint_types``) — and raises
:class:`AssertionError` naming the method (its ``repr``), the check and the measured
number.

The input orientations are the true ones with a heading error per sensor (the
parent of each joint turned by 0°, its child by :data:`CHILD_OFFSET_DEG` and drifting
at :data:`CHILD_DRIFT_DEG_S` after that), what a 6D filter leaves: the
inclination right, the headings apart.

* :func:`check_constraint_output`: every sensor's output is (N, 4) float64, finite,
  unit, and (tag ``keeps_inclination``) has the input's inclination; estimated
  axes are unit (3,) pairs, centres finite (3,) pairs, series (N,).
* :func:`check_constraint_corrects_heading`: after ``settle_time`` s, the relative
  heading across each joint the method acts on is within ``heading_tolerance_deg``
  (RMS) of the truth — from the offset inputs, and from the true orientations (a
  method must not spoil a consistent estimate).
* :func:`check_constraint_heading_invariance`: turning every input by the same
  heading ``Rz(ψ)`` turns every output by ``Rz(ψ)``: the world's heading carries
  no information a magnetometer-free method could use.
* :func:`check_constraint_batch_equals_online`, :func:`check_constraint_reset_reproducible`,
  :func:`check_constraint_invalid_input`, :func:`check_constraint_inputs_not_mutated`:
  as for estimators.

A method declares different tolerances with a ``conformance_tags`` mapping
(:class:`ConstraintTags`). :func:`check_constraint` runs every applicable check;
:func:`parametrize_constraint_checks` makes one pytest test per check.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .. import quaternion as quat
from ..analysis.metrics import relative_heading_error
from ..constraints.base import Constraint, ConstraintResult, SensorJoint
from ..recording import ImuData
from ..stream import SensorReading
from .chain_signals import SIGNAL_TYPES, ChainSignal, chain_signal

ConstraintFactory = Callable[[], Constraint]

#: Heading error of each joint's child sensor in the check inputs, degrees, and its drift, deg/s.
CHILD_OFFSET_DEG = 30.0
CHILD_DRIFT_DEG_S = 0.2
#: Heading by which the invariance check turns every input, degrees.
WORLD_TURN_DEG = 70.0


@dataclass(frozen=True)
class ConstraintTags:
    """What the checks may expect of a constraint method.

    Attributes
    ----------
    online:
        Has a per-sample ``reset``/``update`` path (``Constraint.online``).
    keeps_inclination:
        Changes headings only (every output has its input's inclination).
    settle_time:
        Seconds after which the relative headings are judged.
    heading_tolerance_deg:
        Largest RMS relative heading error after ``settle_time``, degrees.
    batch_tolerance:
        Largest component difference between batch and online output.
    invariance_tolerance_deg:
        Largest angle between ``Rz(ψ) ⊗ output`` and the output of the turned inputs, degrees.
    """

    online: bool = True
    keeps_inclination: bool = True
    settle_time: float = 15.0
    heading_tolerance_deg: float = 2.0
    batch_tolerance: float = 1e-9
    invariance_tolerance_deg: float = 1e-6


_TAG_NAMES = {f.name for f in fields(ConstraintTags)}


def get_constraint_tags(method: Constraint) -> ConstraintTags:
    """The :class:`ConstraintTags` of a method: ``online`` from the class, then its
    ``conformance_tags`` mapping."""
    values: dict[str, Any] = {"online": bool(getattr(method, "online", True))}
    own = getattr(method, "conformance_tags", None)
    if own:
        values.update(dict(own))
    unknown = set(values) - _TAG_NAMES
    if unknown:
        raise ValueError(f"{type(method).__name__}: unknown conformance tag(s) {sorted(unknown)}; "
                         f"known: {sorted(_TAG_NAMES)}")
    return ConstraintTags(**values)


# -- helpers --------------------------------------------------------------------------


def _make(factory: ConstraintFactory) -> Constraint:
    method = factory()
    if not isinstance(method, Constraint):
        raise TypeError(f"the factory returned {type(method).__name__}, not a Constraint")
    return method


def _fail(method: Constraint, check: str, message: str) -> AssertionError:
    return AssertionError(f"{method!r}: {check}: {message}")


def _signals(method: Constraint) -> list[ChainSignal]:
    types = [t for t in SIGNAL_TYPES if t in method.joint_types]
    if not types:
        raise ValueError(f"{type(method).__name__} declares no joint type the checks know "
                         f"(joint_types = {method.joint_types!r}; known: {SIGNAL_TYPES})")
    return [chain_signal(t) for t in types]


def _heading(deg: np.ndarray | float) -> np.ndarray:
    """(N, 4) or (4,) rotations about the world vertical by ``deg``."""
    a = np.radians(np.asarray(deg, dtype=float))
    return quat.from_rotvec(a[..., None] * np.array([0.0, 0.0, 1.0]))


def offset_inputs(s: ChainSignal, method: Constraint) -> dict[str, np.ndarray]:
    """The true orientations with each acted-on joint's child turned by the check's
    heading error (relative to its parent's), see the module docstring."""
    t = np.arange(s.n_samples) / s.rate
    turn = {name: np.zeros(s.n_samples) for name in s.truth}
    for j in s.joints:  # proximal first: a child inherits its parent's error, plus its own
        own = CHILD_OFFSET_DEG + CHILD_DRIFT_DEG_S * t if j.type in method.joint_types else 0.0
        turn[j.child] = turn[j.parent] + own
    return {name: quat.multiply(_heading(turn[name]), q) for name, q in s.truth.items()}


def _apply(method: Constraint, check: str, s: ChainSignal, q: Mapping[str, np.ndarray],
           what: str = "") -> ConstraintResult:
    try:
        return method.apply(s.imu, q, rate=s.rate, joints=s.joints)
    except Exception as exc:  # reported as the check's failure
        raise _fail(method, check, f"apply() raised {type(exc).__name__}: {exc} on {what or s.name}") from exc


def _online(method: Constraint, check: str, s: ChainSignal, q: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    names = tuple(q)
    out = {name: np.empty((s.n_samples, 4)) for name in names}
    try:
        method.reset(s.rate, s.joints, names)
        for k in range(s.n_samples):
            readings = {n: SensorReading(s.imu[n].gyr[k], s.imu[n].acc[k],
                                         None if s.imu[n].mag is None else s.imu[n].mag[k]) for n in names}
            step = method.update(readings, {n: q[n][k] for n in names})
            for n in names:
                out[n][k] = step[n]
    except Exception as exc:
        raise _fail(method, check, f"online update raised {type(exc).__name__}: {exc} on {s.name}") from exc
    return out


def _tilt_change(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Angle between the world's up as each of two orientations sees it, rad (exact near 0)."""
    up = np.array([0.0, 0.0, 1.0])
    a = quat.rotate(quat.conjugate(q), up)
    b = quat.rotate(quat.conjugate(q_ref), up)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def _deg(x: Any) -> float:
    return float(np.degrees(x))


# -- the checks -----------------------------------------------------------------------


def check_constraint_output(constraint_factory: ConstraintFactory) -> None:
    """Outputs are (N, 4) float64, finite and unit for every sensor, with the input's
    inclination (tag ``keeps_inclination``); estimated axes, centres, lengths and series
    have their shapes."""
    name = "check_constraint_output"
    method = _make(constraint_factory)
    tags = get_constraint_tags(method)
    for s in _signals(method):
        q_in = offset_inputs(s, method)
        res = _apply(_make(constraint_factory), name, s, q_in)
        n = s.n_samples
        if set(res.orientations) != set(q_in):
            raise _fail(method, name, f"{s.name}: returned orientations for {sorted(res.orientations)}, "
                        f"expected every sensor given, {sorted(q_in)}")
        for sensor, q in res.orientations.items():
            q = np.asarray(q)
            if q.shape != (n, 4) or q.dtype != np.float64:
                raise _fail(method, name, f"{s.name}: {sensor}: output shape {q.shape} dtype {q.dtype}, "
                            f"expected ({n}, 4) float64")
            if not np.all(np.isfinite(q)):
                raise _fail(method, name, f"{s.name}: {sensor}: non-finite output")
            dev = float(np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)))
            if dev > 1e-6:
                raise _fail(method, name, f"{s.name}: {sensor}: quaternion norm deviates from 1 by {dev:.3g}")
            if tags.keeps_inclination:
                worst = _deg(np.max(_tilt_change(q, q_in[sensor])))
                if worst > 1e-6:
                    raise _fail(method, name, f"{s.name}: {sensor}: changed the inclination by up to "
                                f"{worst:.3g}° (a heading correction turns about the world vertical only)")
        for what, table, unit in (("joint_axes", res.joint_axes, True), ("joint_centers", res.joint_centers, False)):
            for joint, pair in table.items():
                arr = np.asarray(pair, dtype=float)
                if arr.shape != (2, 3) or not np.all(np.isfinite(arr)):
                    raise _fail(method, name, f"{s.name}: {what}[{joint!r}] must be two finite (3,) vectors, "
                                f"got shape {arr.shape}")
                if unit and np.max(np.abs(np.linalg.norm(arr, axis=1) - 1.0)) > 1e-6:
                    raise _fail(method, name, f"{s.name}: {what}[{joint!r}] are not unit vectors")
        for seg, length in res.segment_lengths.items():
            if not (isinstance(length, float) and math.isfinite(length) and length > 0):
                raise _fail(method, name, f"{s.name}: segment_lengths[{seg!r}] = {length!r}, expected a "
                            "positive float (metres)")
        for key, v in res.series.items():
            if np.asarray(v).shape != (n,):
                raise _fail(method, name, f"{s.name}: series[{key!r}] has shape {np.asarray(v).shape}, "
                            f"expected ({n},)")


def _relative_rms(s: ChainSignal, method: Constraint, out: Mapping[str, np.ndarray],
                  first: int) -> dict[str, float]:
    errors = {}
    for j in s.joints:
        if j.type not in method.joint_types:
            continue
        rel = relative_heading_error(out[j.parent][first:], s.truth[j.parent][first:],
                                     out[j.child][first:], s.truth[j.child][first:])
        errors[j.name] = _deg(np.sqrt(np.mean(rel ** 2)))
    return errors


def check_constraint_corrects_heading(constraint_factory: ConstraintFactory) -> None:
    """The relative heading across each acted-on joint ends within tolerance, from
    inputs whose child headings are off (and drift), and from the true orientations."""
    name = "check_constraint_corrects_heading"
    method = _make(constraint_factory)
    tags = get_constraint_tags(method)
    for s in _signals(method):
        first = round(tags.settle_time * s.rate)
        if first >= s.n_samples:
            raise ValueError(f"settle_time {tags.settle_time} s is longer than the check signal")
        for label, q_in in ((f"child {CHILD_OFFSET_DEG:g}° off, drifting {CHILD_DRIFT_DEG_S:g}°/s",
                             offset_inputs(s, method)), ("true orientations", dict(s.truth))):
            res = _apply(_make(constraint_factory), name, s, q_in)
            for joint, err in _relative_rms(s, method, res.orientations, first).items():
                if not err <= tags.heading_tolerance_deg:
                    raise _fail(method, name, f"{s.name}, {label}: relative heading across the {joint} "
                                f"{err:.2f}° RMS after {tags.settle_time:g} s (limit "
                                f"{tags.heading_tolerance_deg:g}°)")


def check_constraint_heading_invariance(constraint_factory: ConstraintFactory) -> None:
    """Inputs turned by a common heading give outputs turned by the same heading."""
    name = "check_constraint_heading_invariance"
    method = _make(constraint_factory)
    tags = get_constraint_tags(method)
    turn = _heading(WORLD_TURN_DEG)
    for s in _signals(method):
        q_in = offset_inputs(s, method)
        base = _apply(_make(constraint_factory), name, s, q_in)
        turned = _apply(_make(constraint_factory), name, s, {k: quat.multiply(turn, q) for k, q in q_in.items()},
                        what=f"{s.name} turned by {WORLD_TURN_DEG:g}°")
        for sensor, q in base.orientations.items():
            angle = _deg(np.max(quat.angle_between(quat.multiply(turn, q), turned.orientations[sensor])))
            if not angle <= tags.invariance_tolerance_deg:
                raise _fail(method, name, f"{s.name}: {sensor}: turning every input by {WORLD_TURN_DEG:g}° "
                            f"about the vertical changed the output by up to {angle:.3g}° more than that turn "
                            f"(limit {tags.invariance_tolerance_deg:g}°); the world heading must not matter")


def check_constraint_batch_equals_online(constraint_factory: ConstraintFactory) -> None:
    """``apply`` equals ``reset`` + ``update`` per sample, orientations and results."""
    name = "check_constraint_batch_equals_online"
    method = _make(constraint_factory)
    tags = get_constraint_tags(method)
    for s in _signals(method):
        q_in = offset_inputs(s, method)
        batch = _apply(_make(constraint_factory), name, s, q_in)
        online_method = _make(constraint_factory)
        online = _online(online_method, name, s, q_in)
        for sensor, qb in batch.orientations.items():
            diff = np.abs(np.asarray(qb) - online[sensor])
            worst = float(np.max(diff))
            if not worst <= tags.batch_tolerance:
                k = int(np.argmax(np.max(diff, axis=1)))
                raise _fail(method, name, f"{s.name}: {sensor}: batch and online differ by {worst:.3g} at "
                            f"sample {k} (limit {tags.batch_tolerance:g})")
        found = online_method.result()
        for what in ("joint_axes", "joint_centers", "segment_lengths"):
            a, b = getattr(batch, what), getattr(found, what)
            if set(a) != set(b) or not all(np.allclose(np.asarray(a[k], dtype=float),
                                                       np.asarray(b[k], dtype=float), atol=1e-9) for k in a):
                raise _fail(method, name, f"{s.name}: {what} differ between batch ({dict(a)}) and online "
                            f"({dict(b)})")
        for what in ("failures", "warnings"):
            a, b = list(getattr(batch, what)), list(getattr(found, what))
            if a != b:
                raise _fail(method, name, f"{s.name}: {what} differ: batch {a}, online {b}")


def check_constraint_reset_reproducible(constraint_factory: ConstraintFactory) -> None:
    """Reusing one method: two ``apply`` runs (and two online runs) are bit-identical."""
    name = "check_constraint_reset_reproducible"
    method = _make(constraint_factory)
    tags = get_constraint_tags(method)
    for s in _signals(method):
        q_in = offset_inputs(s, method)
        first = _apply(method, name, s, q_in).orientations
        second = _apply(method, name, s, q_in).orientations
        runs = [("apply()", first, second)]
        if tags.online:
            runs.append(("reset()+update()", _online(method, name, s, q_in), _online(method, name, s, q_in)))
        for what, a, b in runs:
            for sensor in a:
                if not np.array_equal(a[sensor], b[sensor]):
                    k = int(np.argmax(np.any(np.asarray(a[sensor]) != np.asarray(b[sensor]), axis=1)))
                    raise _fail(method, name, f"two {what} runs on {s.name} differ for {sensor} from sample "
                                f"{k}; reset must rebuild all state")


def _expect_error(method: Constraint, name: str, what: str, call: Callable[[], Any]) -> None:
    try:
        call()
    except ValueError as exc:  # InputDataError is a ValueError
        if not str(exc).strip():
            raise _fail(method, name, f"{what}: raised {type(exc).__name__} without a message") from exc
        return
    except Exception as exc:
        raise _fail(method, name, f"{what}: raised {type(exc).__name__}: {exc}; expected "
                    "InputDataError/ValueError") from exc
    raise _fail(method, name, f"{what}: accepted silently; expected InputDataError/ValueError")


def check_constraint_invalid_input(constraint_factory: ConstraintFactory) -> None:
    """NaN orientations or samples, wrong shapes, mismatched lengths, a missing sensor
    and a joint whose sensor is absent raise ``InputDataError`` (or ``ValueError``)."""
    name = "check_constraint_invalid_input"
    method = _make(constraint_factory)
    tags = get_constraint_tags(method)
    s = _signals(method)[0]
    q_in = offset_inputs(s, method)
    joint = s.joints[-1]
    mid = s.n_samples // 2

    def batch(q: Mapping[str, np.ndarray] | None = None, imu: Mapping[str, ImuData] | None = None,
              joints: Sequence[SensorJoint] | None = None) -> Callable[[], Any]:
        return lambda: _make(constraint_factory).apply(s.imu if imu is None else imu, q_in if q is None else q,
                                                       rate=s.rate, joints=s.joints if joints is None else joints)

    def changed(sensor: str, arr: np.ndarray) -> dict[str, np.ndarray]:
        return {**q_in, sensor: arr}

    nan_q = q_in[joint.child].copy()
    nan_q[mid, 2] = np.nan
    nan_gyr = np.array(s.imu[joint.child].gyr)
    nan_gyr[mid, 0] = np.nan
    bad_imu = dict(s.imu)
    src = s.imu[joint.child]
    bad_imu[joint.child] = ImuData(src.time, nan_gyr, src.acc, src.mag, src.placement)
    missing_imu = {k: v for k, v in s.imu.items() if k != joint.child}
    cases: list[tuple[str, Callable[[], Any]]] = [
        (f"NaN in orientations[{joint.child!r}]", batch(changed(joint.child, nan_q))),
        (f"orientations[{joint.child!r}] of shape (N, 3)", batch(changed(joint.child, q_in[joint.child][:, :3]))),
        (f"orientations[{joint.child!r}] one sample shorter", batch(changed(joint.child, q_in[joint.child][:-1]))),
        (f"NaN in {joint.child}.gyr", batch(imu=bad_imu)),
        (f"no samples of sensor {joint.child!r}", batch(imu=missing_imu)),
        (f"a joint whose child sensor {joint.child!r} has no orientations",
         batch(q={k: v for k, v in q_in.items() if k != joint.child})),
    ]
    for what, call in cases:
        _expect_error(method, name, f"apply() with {what}", call)
    if tags.online:
        names = tuple(q_in)

        def online(readings: Mapping[str, Any], q: Mapping[str, Any]) -> Callable[[], Any]:
            def run() -> None:
                m = _make(constraint_factory)
                m.reset(s.rate, s.joints, names)
                m.update(readings, q)
            return run

        readings = {n: SensorReading(s.imu[n].gyr[0], s.imu[n].acc[0]) for n in names}
        q0 = {n: q_in[n][0] for n in names}
        bad = dict(q0)
        bad[joint.child] = np.array([np.nan, 0.0, 0.0, 1.0])
        short = dict(readings)
        short[joint.child] = SensorReading(s.imu[joint.child].gyr[0][:2], s.imu[joint.child].acc[0])
        ocases = [
            (f"NaN orientation of {joint.child!r}", online(readings, bad)),
            (f"no reading of {joint.child!r}", online({k: v for k, v in readings.items() if k != joint.child}, q0)),
            (f"gyr of shape (2,) for {joint.child!r}", online(short, q0)),
        ]
        for what, call in ocases:
            _expect_error(method, name, f"update() with {what}", call)


def check_constraint_inputs_not_mutated(constraint_factory: ConstraintFactory) -> None:
    """The input orientations keep their values and flags; read-only inputs are accepted."""
    name = "check_constraint_inputs_not_mutated"
    method = _make(constraint_factory)
    s = _signals(method)[0]
    q_in = offset_inputs(s, method)
    before = {k: v.copy() for k, v in q_in.items()}
    _apply(_make(constraint_factory), name, s, q_in)
    for k, v in q_in.items():
        if not v.flags.writeable:
            raise _fail(method, name, f"apply() made the caller's orientations[{k!r}] read-only")
        if not np.array_equal(v, before[k]):
            raise _fail(method, name, f"apply() modified the caller's orientations[{k!r}]")
    frozen = {k: v.copy() for k, v in before.items()}
    for v in frozen.values():
        v.flags.writeable = False
    _apply(_make(constraint_factory), name, s, frozen, what=f"{s.name}, read-only orientations")


#: Every constraint check, in the order they run.
CONSTRAINT_CHECKS: tuple[Callable[[ConstraintFactory], None], ...] = (
    check_constraint_output,
    check_constraint_corrects_heading,
    check_constraint_heading_invariance,
    check_constraint_batch_equals_online,
    check_constraint_reset_reproducible,
    check_constraint_invalid_input,
    check_constraint_inputs_not_mutated,
)
CONSTRAINT_CHECK_NAMES: tuple[str, ...] = tuple(c.__name__ for c in CONSTRAINT_CHECKS)


def applicable_constraint_checks(tags: ConstraintTags) -> list[Callable[[ConstraintFactory], None]]:
    """The checks that apply to a method with these tags."""
    return [c for c in CONSTRAINT_CHECKS if tags.online or c is not check_constraint_batch_equals_online]


def _check_names(what: str, names: Sequence[str]) -> None:
    unknown = sorted(set(names) - set(CONSTRAINT_CHECK_NAMES))
    if unknown:
        raise ValueError(f"{what} names unknown check(s) {unknown}; known: {', '.join(CONSTRAINT_CHECK_NAMES)}")


def check_constraint(constraint_factory: ConstraintFactory, *, skip: Sequence[str] = (),
                     expected_failures: Mapping[str, str] | None = None) -> None:
    """Run every applicable check on ``constraint_factory``; one ``AssertionError`` lists
    every failure. ``expected_failures`` (check name -> measured reason) must fail."""
    xfail = dict(expected_failures or {})
    _check_names("skip", skip)
    _check_names("expected_failures", list(xfail))
    method = _make(constraint_factory)
    failures = []
    for check in applicable_constraint_checks(get_constraint_tags(method)):
        cname = check.__name__
        if cname in skip:
            continue
        try:
            check(constraint_factory)
        except AssertionError as exc:
            if cname not in xfail:
                failures.append(f"  {cname}: {exc}")
        else:
            if cname in xfail:
                failures.append(f"  {cname}: declared to fail ({xfail[cname]}) but passed")
    if failures:
        raise AssertionError(f"{method!r} failed {len(failures)} check(s):\n" + "\n".join(failures))


def parametrize_constraint_checks(factories: Mapping[str, ConstraintFactory], *,
                                  expected_failures: Mapping[str, Mapping[str, str]] | None = None) -> Any:
    """A ``pytest.mark.parametrize`` over ``(constraint_factory, check)`` pairs, ids
    ``{label}-{check name}``; ``expected_failures`` ``{label: {check: reason}}`` become
    strict xfails."""
    import pytest

    xfail = {k: dict(v) for k, v in (expected_failures or {}).items()}
    for label, names in xfail.items():
        if label not in factories:
            raise ValueError(f"expected_failures names unknown constraint label {label!r}")
        _check_names(f"expected_failures[{label!r}]", list(names))
    params = []
    for label, factory in factories.items():
        for check in applicable_constraint_checks(get_constraint_tags(_make(factory))):
            cname = check.__name__
            marks = ([pytest.mark.xfail(strict=True, raises=AssertionError, reason=xfail[label][cname])]
                     if cname in xfail.get(label, {}) else [])
            ident = re.sub(r"\s+", "", label)
            params.append(pytest.param(factory, check, marks=marks, id=f"{ident}-{cname}"))
    return pytest.mark.parametrize(("constraint_factory", "check"), params)
