"""Simulated subjects: arm segment lengths from stature.

The paper's experiments used eight subjects whose limb lengths were measured
before testing (Zhou & Hu 2010, Sec. III-B). The simulated subjects here are eight
statures from 1.55 to 1.90 m in steps of 5 cm, named ``"S1"`` … ``"S8"``, with
segment lengths as fixed fractions of the stature ``H`` after Winter's
anthropometric proportions (D. A. Winter, *Biomechanics and Motor Control of Human
Movement*, 4th ed., Wiley 2009, Fig. 4.1 and Table 4.1, after Drillis & Contini
1966):

* upper arm, shoulder (glenohumeral centre) to elbow: ``0.186 H``;
* forearm, elbow to wrist centre: ``0.146 H``.

So the 1.70 m subject has a 0.316 m upper arm and a 0.248 m forearm (the
simulator's defaults, 0.30 and 0.25 m, are a subject of about 1.65–1.70 m).
Winter's proportions are population averages; individuals differ by a few per
cent, which :class:`~.source.SyntheticArmSource`'s ``length_measurement_error``
can stand in for.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from ...errors import ParameterError

#: Upper-arm length over stature (Winter 2009, Fig. 4.1).
UPPER_ARM_FRACTION = 0.186
#: Forearm (elbow to wrist centre) length over stature (Winter 2009, Fig. 4.1).
FOREARM_FRACTION = 0.146


@dataclass(frozen=True)
class Subject:
    """One simulated subject.

    Attributes
    ----------
    name:
        Identifier (``"S1"`` …), used in recording names and ``meta["subject"]``.
    number:
        Position in :data:`SUBJECTS`, from 1; part of the subject's random streams,
        so a subject's sensor errors for a seed do not depend on which other
        subjects a scenario lists.
    stature:
        Standing height, metres.
    """

    name: str
    number: int
    stature: float

    @property
    def upper_arm_length(self) -> float:
        """Shoulder–elbow length, metres (``0.186 · stature``)."""
        return round(UPPER_ARM_FRACTION * self.stature, 4)

    @property
    def forearm_length(self) -> float:
        """Elbow–wrist-centre length, metres (``0.146 · stature``)."""
        return round(FOREARM_FRACTION * self.stature, 4)

    def as_meta(self) -> dict[str, float | str]:
        """JSON-able description (name, stature and true segment lengths, metres)."""
        return {
            "name": self.name,
            "stature": self.stature,
            "upper_arm_length": self.upper_arm_length,
            "forearm_length": self.forearm_length,
        }


_STATURES = (1.55, 1.60, 1.65, 1.70, 1.75, 1.80, 1.85, 1.90)

#: The built-in subjects by name: ``"S1"`` (1.55 m) … ``"S8"`` (1.90 m).
SUBJECTS: Mapping[str, Subject] = MappingProxyType(
    {f"S{i}": Subject(f"S{i}", i, h) for i, h in enumerate(_STATURES, start=1)}
)


def get_subject(name: object) -> Subject:
    """The subject called ``name``; :class:`ParameterError` listing the valid names otherwise."""
    if isinstance(name, str) and name in SUBJECTS:
        return SUBJECTS[name]
    raise ParameterError(
        f"subjects: unknown subject {name!r}",
        hint="built-in subjects: " + ", ".join(
            f"{s.name} ({s.stature:.2f} m)" for s in SUBJECTS.values()
        ),
    )
