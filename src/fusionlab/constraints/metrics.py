"""Metrics of what the constraint methods estimated, against a recording's known joints.

A recording that knows its joints (the simulator's do) carries, in sensor frames,

* ``meta["joint_axes"]``: joint name -> joint type (``"hinge"``, ``"2dof"``) ->
  ``[[parent-sensor axis], [child-sensor axis]]`` (unit vectors; for a hinge the one
  axis in both frames, for a 2-DoF joint the first axis in the parent's and the second
  in the child's sensor frame), for each type the joint truly is;
* ``meta["joint_centers"]``: joint name -> ``[[centre in the parent sensor's frame],
  [in the child's]]``, metres.

For every axis a method estimated, ``joint_axis_error`` (target: the joint) is the
larger of the two angles between estimated and true axis, in degrees, taken without
regard to sign (a method's sign convention need not be the recording's).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..analysis.metrics import MetricValue
from ..kinematics.joints import Joint
from ..recording import Recording
from .base import ConstraintResult


def axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two axes, degrees in [0, 90], sign ignored."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c = abs(float(a @ b)) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(min(1.0, c))))


def constraint_metrics(recording: Recording, results: Sequence[tuple[str, ConstraintResult]],
                       joints: Sequence[Joint]) -> list[MetricValue]:
    """``joint_axis_error`` (deg) of every estimated axis the recording knows the truth of.

    ``joints`` are the body model's definitions (the type of each joint says which
    true axes apply). When several methods of a chain estimate the same joint's axes,
    the last estimate counts (it is the one the later methods used).
    """
    truth = recording.meta.get("joint_axes")
    if not isinstance(truth, Mapping) or not results:
        return []
    types = {j.name: j.type for j in joints}
    found: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for _, result in results:
        found.update(result.joint_axes)
    out = []
    for joint, (a, b) in found.items():
        known = truth.get(joint)
        if not isinstance(known, Mapping) or types.get(joint) not in known:
            continue
        ta, tb = (np.asarray(v, dtype=float) for v in known[types[joint]])
        error = max(axis_angle_deg(a, ta), axis_angle_deg(b, tb))
        out.append(MetricValue(joint, "joint_axis_error", error, "deg"))
    return out
