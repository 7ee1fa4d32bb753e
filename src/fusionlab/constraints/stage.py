"""The constraint stage of the pipeline: the body model's joints, translated to sensors,
and a chain of constraint methods applied to one estimator's orientations.

``Source → per-sensor Estimators → constraints → BodyModel``: the runner (and the
traces) call :func:`constrain_sensors` between :func:`fusionlab.runner.estimate_sensors`
and the body model; the live pipeline does the same per sample
(:class:`fusionlab.live.LivePipeline`).

A chain applies its methods in order, each to the previous one's output. What a
method estimates is handed on: a joint axis or a joint centre one method estimated
is given to the methods after it as if declared (so an axis estimated once is used by
a later heading correction), and segment lengths go to the body model
(:meth:`~fusionlab.kinematics.base.BodyModel.adopt_segment_lengths`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..errors import FusionlabError, InputDataError
from ..kinematics.joints import Joint
from ..recording import Recording
from .base import Constraint, ConstraintResult, SensorJoint

FloatArray = NDArray[np.float64]


def sensor_segments(recording: Recording) -> dict[str, str]:
    """sensor name -> the segment it is on: its placement's segment, else its own name."""
    return {name: imu.placement.segment if imu.placement is not None else name
            for name, imu in recording.sensors.items()}


def sensor_joints(joints: Sequence[Joint], segment_of: Mapping[str, str]) -> tuple[SensorJoint, ...]:
    """The joints that have a sensor on both of their segments, with those sensors.

    Parameters
    ----------
    joints:
        The body model's joint definitions, proximal first.
    segment_of:
        sensor name -> segment (:func:`sensor_segments`); a segment with two sensors
        is an error.
    """
    by_segment: dict[str, str] = {}
    for sensor, seg in segment_of.items():
        if seg in by_segment:
            raise InputDataError(f"sensors {by_segment[seg]!r} and {sensor!r} are both on segment "
                                 f"{seg!r}; a joint constraint needs one sensor per segment")
        by_segment[seg] = sensor
    return tuple(SensorJoint(j, by_segment[j.parent], by_segment[j.child]) for j in joints
                 if j.parent in by_segment and j.child in by_segment)


def _handed_on(joints: tuple[SensorJoint, ...], result: ConstraintResult) -> tuple[SensorJoint, ...]:
    """``joints`` with the axes and centres ``result`` estimated filled in."""
    out = []
    for j in joints:
        changes: dict[str, object] = {}
        if j.name in result.joint_axes and j.type != "spherical":
            changes["axes"] = tuple(tuple(float(x) for x in a) for a in result.joint_axes[j.name])
        if j.name in result.joint_centers:
            changes["centers"] = tuple(tuple(float(x) for x in c) for c in result.joint_centers[j.name])
        out.append(replace(j, joint=replace(j.joint, **changes)) if changes else j)
    return tuple(out)


def constrain_sensors(constraints: Sequence[tuple[str, Constraint]], recording: Recording,
                      sensor_q: Mapping[str, FloatArray], body_model: object
                      ) -> tuple[dict[str, FloatArray], list[tuple[str, ConstraintResult]]]:
    """Apply a chain of constraint methods to one estimator's sensor orientations.

    Parameters
    ----------
    constraints:
        (label, method) pairs, applied in order.
    recording:
        The recording the orientations were estimated from (its samples, rate and
        sensor placements).
    sensor_q:
        sensor name -> (N, 4) estimated orientations, sensor→world.
    body_model:
        The body model whose :meth:`~fusionlab.kinematics.base.BodyModel.joint_definitions`
        the methods enforce; estimated segment lengths are handed to it.

    Returns
    -------
    (sensor name -> (N, 4) corrected orientations, [(label, result), ...]).

    Raises
    ------
    FusionlabError
        A method that reports failures (its lines, prefixed by its label), or that
        finds no joint it can act on (naming the joints declared and the segments
        without a sensor).
    """
    if not constraints:
        return dict(sensor_q), []
    definitions = tuple(body_model.joint_definitions())  # type: ignore[attr-defined]
    segment_of = sensor_segments(recording)
    joints = sensor_joints(definitions, {s: seg for s, seg in segment_of.items() if s in sensor_q})
    q = dict(sensor_q)
    results: list[tuple[str, ConstraintResult]] = []
    for label, method in constraints:
        if not method.applicable(joints):
            raise InputDataError(_nothing_to_do(label, method, definitions, joints, segment_of))
        result = method.apply(recording.sensors, q, rate=recording.rate, joints=joints)
        if result.failures:
            raise FusionlabError(f"{label}: " + "; ".join(result.failures))
        q = {s: np.asarray(v, dtype=float) for s, v in result.orientations.items()}
        joints = _handed_on(joints, result)
        if result.segment_lengths:
            body_model.adopt_segment_lengths(result.segment_lengths)  # type: ignore[attr-defined]
        results.append((label, result))
    return q, results


def constraint_flags(results: Sequence[tuple[str, ConstraintResult]], definitions: Sequence[Joint]) -> list[str]:
    """The methods' warnings as run flags (:attr:`fusionlab.runner.RunOutcome.flags`):
    ``"<child segment>: <label>: <warning>"``, the segment whose orientation the method
    corrected at the joint the warning names (its first word), so that the tables mark
    that segment's rows and the joint positions below it."""
    child = {d.name: d.child for d in definitions}
    flags = []
    for label, result in results:
        for warning in result.warnings:
            segment = child.get(warning.split(":", 1)[0].strip())
            flags.append(f"{segment}: {label}: {warning}" if segment else f"{label}: {warning}")
    return flags


def _nothing_to_do(label: str, method: Constraint, definitions: Sequence[Joint],
                   joints: Sequence[SensorJoint], segment_of: Mapping[str, str]) -> str:
    types = " and ".join(method.joint_types)
    if not definitions:
        return (f"{label}: acts on {types} joints, and the body model declares no joint "
                "(set its joints parameter)")
    usable = {j.name for j in joints}
    segments = set(segment_of.values())
    parts = []
    for d in definitions:
        lacking = [s for s in (d.parent, d.child) if s not in segments]
        state = f"no sensor on {' or '.join(lacking)}" if lacking else ("usable" if d.name in usable else "")
        parts.append(f"{d.name} ({d.type}{', ' + state if state else ''})")
    return f"{label}: acts on {types} joints, and none is usable; the body model declares " + ", ".join(parts)
