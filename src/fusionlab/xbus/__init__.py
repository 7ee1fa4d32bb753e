"""The Xsens Xbus protocol of first-generation MTx sensors and the Xbus Master.

Pure, I/O-free building blocks for the MTx hardware source, the device emulator,
the recorder and the replay (specification: ``/work/shared/docs/xbus.md``):

* :mod:`~fusionlab.xbus.codec` — :class:`Message`, :func:`encode`, :func:`decode_frame`,
  the :class:`MID` constants, request builders (:func:`go_to_config`,
  :func:`set_period`, …), payload parsers and the :class:`Configuration` payload.
* :mod:`~fusionlab.xbus.parser` — :class:`StreamParser`, the incremental parser that
  resynchronises after garbage and counts what it dropped.
* :mod:`~fusionlab.xbus.mtdata` — legacy MTData (0x32): :class:`OutputConfig`,
  :func:`decode_mtdata`, :func:`encode_mtdata`, sample-counter unwrapping.
* :mod:`~fusionlab.xbus.mtb` — ``.mtb`` logs: :class:`MtbReader`, :func:`read_mtb`,
  :class:`MtbWriter` (the only module here that touches files).
"""

from __future__ import annotations

# The package namespace is the union of its I/O-free modules' public names; each
# module's ``__all__`` is the one list of them.
from . import codec, mtb, mtdata, parser
from .codec import *  # noqa: F403
from .mtb import *  # noqa: F403
from .mtdata import *  # noqa: F403
from .parser import *  # noqa: F403

__all__ = sorted({*codec.__all__, *mtb.__all__, *mtdata.__all__, *parser.__all__})
