"""The :class:`Source` interface.

A source produces :class:`~fusionlab.recording.Recording` objects. Parameters are
the explicit keyword arguments of ``__init__`` (checked against scenario files, as
for estimators); no work happens in ``__init__``.

A scenario asks a source for its recordings with one seed per repetition. A
stochastic source (a simulation) yields one recording per seed, reproducibly; a
deterministic source (files on disk) ignores the seeds and yields its trials.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

from ..recording import Recording


class Source(ABC):
    """Base class of sources (see the module docstring)."""

    #: True if the recordings depend on the seeds (simulations).
    stochastic: ClassVar[bool] = False

    @classmethod
    def param_names(cls) -> list[str]:
        """Names of the constructor's keyword parameters."""
        return [p for p in inspect.signature(cls.__init__).parameters if p != "self"]

    def get_params(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.param_names()}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    @abstractmethod
    def count(self, seeds: Sequence[int]) -> int:
        """How many recordings :meth:`recordings` will yield for these seeds."""

    @abstractmethod
    def recordings(self, seeds: Sequence[int]) -> Iterator[Recording]:
        """Yield the recordings, one per seed for a stochastic source."""
