"""Daily activities for the simulated arm (Zhou & Hu Task 2): reach, hand to mouth, drink.

The other two activities of the paper's Task 2, ``flexion_extension`` and
``elevation``, are :class:`~.motion.FlexionExtension` and :class:`~.motion.Elevation`.

Each activity here is a cyclic sequence of *keyframes* of anatomical joint angles.
Between consecutive keyframes every angle moves by :func:`~.motion.smooth_step`
(C^∞, zero velocity and acceleration at both keyframes, a bell-shaped velocity
profile like that of human point-to-point movements, Flash & Hogan 1985, J.
Neurosci. 5(7):1688). The first and the last keyframe are the starting pose, so each
cycle of ``period`` seconds starts and ends there, and cycles join smoothly; the
ramp of :class:`~.motion.JointAngleMotion` blends the first cycle in.

Anatomical angles and their mapping to :func:`~.motion.arm_orientations` (right
arm, subject facing +x, starting pose: upper arm hanging, elbow at 90°, forearm
forward, palm down):

* ``flexion`` (shoulder elevation forward) → pitch ``−flexion``;
* ``abduction`` (elevation to the side, away from the body) → roll ``−abduction``;
* ``rotation`` → yaw about the vertical, positive medial: with the upper arm hanging
  it is internal rotation of the humerus (the forearm swings towards the body), with
  the arm raised forward it is horizontal adduction;
* ``elbow`` → elbow flexion β (0 = straight, 90 = starting pose);
* ``supination`` → forearm axial rotation ρ from the palm-down starting pose
  (≈ 70–90° turns the palm to face medially, "thumb up").

Shoulder angles are applied as ``Rz(rotation) · Ry(−flexion) · Rx(−abduction)`` in
world axes, so they are anatomical only approximately when combined (the shoulder's
"Euler angle" conventions differ between studies; ISB uses a Y-X-Y sequence).

Ranges used, and where they come from (all **approximate**: they are typical
healthy-adult values rounded from the ADL kinematics literature, quoted from
memory of these sources rather than re-derived, and the literature varies with
the task set-up and the angle convention):

* elbow: a 30°–130° flexion arc and about 50° pronation / 50° supination suffice for
  most activities of daily living (Morrey et al. 1981, J. Bone Joint Surg. Am.
  63(6):872); eating and drinking need peak flexion of about 130°–140°
  (Safaee-Rad et al. 1990, Arch. Phys. Med. Rehabil. 71(7):505; Magermans et
  al. 2005, Clin. Biomech. 20(6):591).
* shoulder: hand-to-mouth and drinking use about 30°–50° of elevation with some
  abduction and medial rotation (Magermans et al. 2005; van Andel et al. 2008, Gait
  Posture 27(1):120; Murray & Johnson 2004, Clin. Biomech. 19(6):586); forward
  reaching to a target near shoulder height uses about 70°–90° of flexion with the
  elbow extended to about 10°–30° of flexion.
* timing: a reach to a target takes about 1 s, and a whole drinking task
  (reach, transport to the mouth, drink, transport back, return) a few seconds
  (Alt Murphy et al. 2011, J. NeuroEng. Rehabil. 8:29, report phases of about
  0.5–2 s); the default periods (4, 4 and 8 s) fit five repetitions into a 20 s
  (reach, hand to mouth) or 40 s (drink) session at an unhurried pace.

The peak angles of each activity are listed in its class docstring; the positions
they produce scale with the segment lengths, and any lengths work (the activities
are joint-angle trajectories, no target has to be reached).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...errors import ParameterError
from ...validation import check_positive
from .motion import ELBOW_START, FloatArray, JointAngleMotion, register_motion, smooth_step

#: Keyframe layout: (phase in [0, 1], flexion, abduction, rotation, elbow, supination),
#: angles in degrees (see the module docstring).
Keyframe = tuple[float, float, float, float, float, float]

_REST: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 90.0, 0.0)


def _interpolate_keyframes(
    phase: FloatArray, keyframes: tuple[Keyframe, ...]
) -> FloatArray:
    """(N, 5) anatomical angles (degrees) at ``phase`` in [0, 1) by smooth steps."""
    k = np.asarray(keyframes, dtype=float)
    times, values = k[:, 0], k[:, 1:]
    out = np.tile(values[0], (phase.shape[0], 1))
    for i in range(len(times) - 1):
        s = smooth_step((phase - times[i]) / (times[i + 1] - times[i]))
        out += s[:, None] * (values[i + 1] - values[i])
    return out


@dataclass(frozen=True, kw_only=True)
class KeyframeActivity(JointAngleMotion):
    """A cyclic activity given by keyframes of anatomical joint angles.

    Subclasses set :attr:`KEYFRAMES` (the first and last at the starting pose, phases
    strictly increasing from 0 to 1).

    Attributes
    ----------
    period:
        Duration of one cycle, s.
    """

    KEYFRAMES: ClassVar[tuple[Keyframe, ...]] = ()

    period: float = 4.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive("period", self.period)
        k = np.asarray(self.KEYFRAMES, dtype=float)
        if (
            k.ndim != 2
            or k.shape[1] != 6
            or k[0, 0] != 0.0
            or k[-1, 0] != 1.0
            or np.any(np.diff(k[:, 0]) <= 0)
            or not np.allclose(k[0, 1:], _REST)
            or not np.allclose(k[-1, 1:], _REST)
        ):
            raise ParameterError(f"invalid keyframes for motion {self.name!r}")

    def anatomical_angles(self, tau: FloatArray) -> FloatArray:
        """(N, 5) unblended (flexion, abduction, rotation, elbow, supination), degrees,
        at motion times ``tau`` (s)."""
        phase = np.mod(np.asarray(tau, dtype=float) / self.period, 1.0)
        return _interpolate_keyframes(phase, self.KEYFRAMES)

    def joint_offsets(self, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        a = np.radians(self.anatomical_angles(tau))
        sh = np.stack([-a[:, 1], -a[:, 0], a[:, 2]], axis=1)  # roll, pitch, yaw
        return sh, a[:, 3] - ELBOW_START, a[:, 4]


@dataclass(frozen=True, kw_only=True)
class Reach(KeyframeActivity):
    """Forward reach to a target near shoulder height, brief hold, return, rest.

    Peak: shoulder flexion 80°, abduction 10°, rotation 0°, elbow extended to 20°,
    supination 30° (palm turning towards the target). Phases of the default 4 s
    cycle: reach 1.2 s, hold 0.6 s, return 1.2 s, rest 1 s.

    Attributes
    ----------
    period:
        Cycle duration, s.
    """

    name: ClassVar[str] = "reach"
    KEYFRAMES: ClassVar[tuple[Keyframe, ...]] = (
        (0.0, *_REST),
        (0.30, 80.0, 10.0, 0.0, 20.0, 30.0),
        (0.45, 80.0, 10.0, 0.0, 20.0, 30.0),
        (0.75, *_REST),
        (1.0, *_REST),
    )

    period: float = 4.0


@dataclass(frozen=True, kw_only=True)
class HandToMouth(KeyframeActivity):
    """Hand to the mouth (as in eating), brief hold, back, rest.

    Peak: shoulder flexion 45°, abduction 20°, medial rotation 50°, elbow flexion
    140°, supination 70° (palm towards the face); with the default segments the
    wrist ends about 0.15 m in front of, 0.12 m medial to and 0.04 m above the
    shoulder, the hand at the mouth. Phases of the default 4 s cycle:
    up 1.4 s, hold 0.6 s, down 1.4 s, rest 0.6 s.

    Attributes
    ----------
    period:
        Cycle duration, s.
    """

    name: ClassVar[str] = "hand_to_mouth"
    KEYFRAMES: ClassVar[tuple[Keyframe, ...]] = (
        (0.0, *_REST),
        (0.35, 45.0, 20.0, 50.0, 140.0, 70.0),
        (0.50, 45.0, 20.0, 50.0, 140.0, 70.0),
        (0.85, *_REST),
        (1.0, *_REST),
    )

    period: float = 4.0


@dataclass(frozen=True, kw_only=True)
class Drink(KeyframeActivity):
    """Drinking from a glass on the table: reach, grasp, to the mouth, drink, back,
    release, return.

    Keyframes (default 8 s cycle): reach to the glass (shoulder flexion 35°,
    abduction 5°, elbow 50°, supination 70° "thumb up") by 1.2 s, grasp until
    1.6 s, transport to the mouth (flexion 45°, abduction 20°, medial rotation 50°,
    elbow 130°) by 3.2 s, drink (tilting the glass: flexion 50°, abduction 25°,
    elbow 135°, supination 80°) until 4.4 s, back to the mouth position by 5.2 s,
    glass down on the table by 6.4 s, release until 6.8 s, back to the starting pose
    by 7.6 s, rest.

    Attributes
    ----------
    period:
        Cycle duration, s.
    """

    name: ClassVar[str] = "drink"
    KEYFRAMES: ClassVar[tuple[Keyframe, ...]] = (
        (0.0, *_REST),
        (0.15, 35.0, 5.0, 0.0, 50.0, 70.0),
        (0.20, 35.0, 5.0, 0.0, 50.0, 70.0),
        (0.40, 45.0, 20.0, 50.0, 130.0, 70.0),
        (0.55, 50.0, 25.0, 50.0, 135.0, 80.0),
        (0.65, 45.0, 20.0, 50.0, 130.0, 70.0),
        (0.80, 35.0, 5.0, 0.0, 50.0, 70.0),
        (0.85, 35.0, 5.0, 0.0, 50.0, 70.0),
        (0.95, *_REST),
        (1.0, *_REST),
    )

    period: float = 8.0


#: The five daily activities of the paper's Task 2, by motion name.
DAILY_ACTIVITIES: tuple[str, ...] = (
    "reach",
    "hand_to_mouth",
    "drink",
    "flexion_extension",
    "elevation",
)

ACTIVITY_CLASSES: tuple[type[KeyframeActivity], ...] = (Reach, HandToMouth, Drink)

for _cls in ACTIVITY_CLASSES:
    register_motion(_cls)

__all__ = [
    "ACTIVITY_CLASSES",
    "DAILY_ACTIVITIES",
    "Drink",
    "HandToMouth",
    "KeyframeActivity",
    "Reach",
]
