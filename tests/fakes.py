"""Small fake components for tests of the scenario machinery (not of the science)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Literal

import numpy as np

from fusionlab.errors import ParameterError
from fusionlab.estimators.base import Estimator
from fusionlab.hookspecs import hookimpl
from fusionlab.recording import GroundTruth, ImuData, Recording
from fusionlab.sources.base import Source


class Frozen(Estimator):
    """Returns its initial orientation forever."""

    def __init__(self, gain: float = 0.5, mode: Literal["a", "b"] = "a", axes: tuple[float, float, float] = (0.0, 0.0, 1.0)):
        if not 0 <= gain <= 1:
            raise ParameterError("gain must be in [0, 1]")
        self.gain = gain
        self.mode = mode
        self.axes = axes

    def _reset(self, rate, q0):  # noqa: ANN001, ANN202
        self.q_ = np.array([1.0, 0, 0, 0]) if q0 is None else q0

    def _update(self, gyr, acc, mag, first):  # noqa: ANN001, ANN202
        return self.q_


class Exploding(Frozen):
    """Raises in the middle of a run."""

    def _update(self, gyr, acc, mag, first):  # noqa: ANN001, ANN202
        raise RuntimeError("boom at sample k")


class StillSource(Source):
    """One still sensor with its true orientation: identity."""

    stochastic = True

    def __init__(self, samples: int = 50):
        self.samples = samples

    def count(self, seeds: Sequence[int]) -> int:
        return len(seeds)

    def recordings(self, seeds: Sequence[int]) -> Iterator[Recording]:
        for i, seed in enumerate(seeds):
            n = self.samples
            t = np.arange(n) / 10.0
            rng = np.random.default_rng(seed)
            imu = ImuData(t, rng.normal(0, 1e-3, (n, 3)), np.tile([0, 0, 9.81], (n, 1)))
            q = np.tile([1.0, 0, 0, 0], (n, 1))
            yield Recording(f"still/{i}", 10.0, {"imu": imu}, static_samples=5,
                            truth=GroundTruth(sensor_orientations={"imu": q}))


class FakePlugin:
    @staticmethod
    @hookimpl
    def fusionlab_register_estimators(register):  # noqa: ANN001, ANN205
        register("frozen", Frozen)
        register("exploding", Exploding)

    @staticmethod
    @hookimpl
    def fusionlab_register_sources(register):  # noqa: ANN001, ANN205
        register("still", StillSource)
