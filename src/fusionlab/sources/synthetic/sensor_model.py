"""IMU error model: what turns the simulator's ideal signals into sensor readings.

Each of the three channels (gyroscope rad/s, accelerometer m/s², magnetometer µT)
has its own :class:`ChannelErrors`. Per axis, in this order, a true signal ``x``
(N, 3) in the sensor frame becomes

1. ``y = diag(1 + k) (I + C) x`` — axis misalignment / cross-coupling ``C``
   (off-diagonal, small angles in rad: fixed ``cross_coupling`` plus a
   per-repetition draw of σ ``cross_coupling_sigma``), then scale-factor error
   ``k`` (fixed ``scale_factor`` plus a draw of σ ``scale_factor_sigma``);
2. ``y += b + b_on + b_walk[k] + n[k]`` — constant ``bias``, a per-repetition
   turn-on bias of σ ``turn_on_bias_sigma``, a bias random walk
   (``b_walk[0] = 0``, increments of std ``bias_walk_density · √dt``) and white
   noise of per-sample std ``sqrt(noise_density² · rate + noise_std²)``;
3. saturation: clip to ``±range``;
4. quantisation: round to a multiple of ``lsb``.

White noise is specified as a density (unit/√Hz) with per-sample std
``density · √rate``: integrated over time it gives a random walk of std
``density · √t`` (the angle random walk of a gyroscope), whatever the rate.
``noise_std`` adds a rate-independent per-sample std for figures quoted that way
(the MTx magnetometer).

Every random quantity is drawn from its own child of the caller's
:class:`numpy.random.Generator` (``Generator.spawn``), so one seed gives
bit-identical output, and switching one error term on or off leaves the
realisations of the others unchanged. A term that is exactly zero is skipped, so
the ``ideal`` preset returns its input unchanged.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import ParameterError

FloatArray = NDArray[np.float64]
Axes = tuple[float, float, float]

_ZERO3: Axes = (0.0, 0.0, 0.0)
_INF3: Axes = (math.inf, math.inf, math.inf)
_ZERO33: tuple[Axes, Axes, Axes] = (_ZERO3, _ZERO3, _ZERO3)

_PER_AXIS = (
    "noise_density",
    "noise_std",
    "bias",
    "turn_on_bias_sigma",
    "bias_walk_density",
    "scale_factor",
    "scale_factor_sigma",
    "range",
    "lsb",
)
_SIGNED = ("bias", "scale_factor")


def _axes(name: str, value: Any) -> Axes:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name} must be a number or 3 numbers (x, y, z), got {value!r}"
        ) from None
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ParameterError(f"{name} must be a number or 3 numbers (x, y, z), got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _noise_factor(factor: Any) -> float:
    number = isinstance(factor, (int, float, np.integer, np.floating)) and not isinstance(factor, bool)
    if not (number and math.isfinite(factor) and factor >= 0):
        raise ParameterError(f"noise_scale must be a finite number >= 0, got {factor!r}")
    return float(factor)


@dataclass(frozen=True)
class ChannelErrors:
    """Error terms of one sensor channel (per axis x, y, z of the sensor frame).

    Per-axis attributes accept a number (same on every axis) or three numbers and are
    stored as 3-tuples. ``unit`` is the channel's unit (rad/s, m/s² or µT).

    Attributes
    ----------
    noise_density:
        White-noise density, unit/√Hz (per-sample std ``density · √rate``).
    noise_std:
        Additional rate-independent per-sample white-noise std, unit.
    bias:
        Constant bias, unit.
    turn_on_bias_sigma:
        1σ of a bias drawn once per repetition (turn-on to turn-on repeatability), unit.
    bias_walk_density:
        Bias random-walk density, unit/√s (std of the bias after ``t`` seconds is
        ``bias_walk_density · √t``).
    scale_factor:
        Fixed relative scale-factor error (0.01 = +1 %).
    scale_factor_sigma:
        1σ of a relative scale-factor error drawn once per repetition.
    cross_coupling:
        Fixed 3×3 cross-axis coupling (off-diagonal elements, rad; the diagonal must
        be zero — use ``scale_factor`` for gains): ``y = (I + C) x``.
    cross_coupling_sigma:
        1σ of each off-diagonal element drawn once per repetition, rad.
    range:
        Measurement range, unit: outputs are clipped to ``±range``.
    lsb:
        Quantisation step, unit (0 = none).
    """

    noise_density: Axes | float = _ZERO3
    noise_std: Axes | float = _ZERO3
    bias: Axes | float = _ZERO3
    turn_on_bias_sigma: Axes | float = _ZERO3
    bias_walk_density: Axes | float = _ZERO3
    scale_factor: Axes | float = _ZERO3
    scale_factor_sigma: Axes | float = _ZERO3
    cross_coupling: tuple[Axes, Axes, Axes] = _ZERO33
    cross_coupling_sigma: float = 0.0
    range: Axes | float = _INF3
    lsb: Axes | float = _ZERO3

    def __post_init__(self) -> None:
        for name in _PER_AXIS:
            v = _axes(name, getattr(self, name))
            if name == "range":
                if not all(x > 0 for x in v) or any(math.isnan(x) for x in v):
                    raise ParameterError(f"range must be > 0 (inf for none), got {v}")
            elif name in _SIGNED:
                if not all(math.isfinite(x) for x in v):
                    raise ParameterError(f"{name} must be finite, got {v}")
                if name == "scale_factor" and not all(x > -1 for x in v):
                    raise ParameterError(f"scale_factor must be > -1, got {v}")
            elif not all(math.isfinite(x) and x >= 0 for x in v):
                raise ParameterError(f"{name} must be finite and >= 0, got {v}")
            object.__setattr__(self, name, v)
        c = np.asarray(self.cross_coupling, dtype=float)
        if c.shape != (3, 3) or not np.all(np.isfinite(c)) or np.any(np.diag(c) != 0):
            raise ParameterError(
                "cross_coupling must be a finite 3x3 matrix with a zero diagonal, "
                f"got {self.cross_coupling!r}"
            )
        object.__setattr__(self, "cross_coupling", tuple(tuple(float(x) for x in row) for row in c))
        s = self.cross_coupling_sigma
        if not (isinstance(s, (int, float)) and math.isfinite(s) and s >= 0):
            raise ParameterError(f"cross_coupling_sigma must be finite and >= 0, got {s!r}")

    @property
    def is_ideal(self) -> bool:
        """True if :meth:`apply` returns its input unchanged."""
        return self == ChannelErrors()

    def with_noise_scale(self, factor: float) -> ChannelErrors:
        """A copy with both white-noise terms (``noise_density`` and ``noise_std``)
        multiplied by ``factor`` (≥ 0), so the per-sample noise std scales by
        ``factor``; every other term is kept."""
        f = _noise_factor(factor)
        return replace(
            self,
            noise_density=tuple(f * v for v in self.noise_density),  # type: ignore[union-attr]
            noise_std=tuple(f * v for v in self.noise_std),  # type: ignore[union-attr]
        )

    def noise_sigma(self, rate: float) -> FloatArray:
        """(3,) per-sample white-noise std at ``rate`` Hz, unit."""
        d = np.asarray(self.noise_density)
        s = np.asarray(self.noise_std)
        return np.sqrt(d * d * rate + s * s)

    def apply(self, x: ArrayLike, rate: float, rng: np.random.Generator) -> FloatArray:
        """Corrupt a true signal.

        Parameters
        ----------
        x:
            (N, 3) true signal in the sensor frame, unit.
        rate:
            Sample rate, Hz.
        rng:
            Generator with a seed sequence (from ``numpy.random.default_rng``);
            five children are spawned from it (turn-on bias, scale factor,
            cross-coupling, bias walk, white noise), whatever terms are active.

        Returns
        -------
        (N, 3) measured signal, unit (a new array).
        """
        y = np.array(x, dtype=float)
        if y.ndim != 2 or y.shape[1] != 3:
            raise ValueError(f"x must have shape (N, 3), got {y.shape}")
        n = y.shape[0]
        g_on, g_scale, g_cross, g_walk, g_noise = rng.spawn(5)

        cross = np.asarray(self.cross_coupling)
        if self.cross_coupling_sigma > 0:
            draw = g_cross.standard_normal((3, 3)) * self.cross_coupling_sigma
            np.fill_diagonal(draw, 0.0)
            cross = cross + draw
        if np.any(cross != 0):
            y = y @ (np.eye(3) + cross).T
        k = np.asarray(self.scale_factor)
        if any(self.scale_factor_sigma):
            k = k + np.asarray(self.scale_factor_sigma) * g_scale.standard_normal(3)
        if np.any(k != 0):
            y = y * (1.0 + k)

        bias = np.asarray(self.bias)
        if any(self.turn_on_bias_sigma):
            bias = bias + np.asarray(self.turn_on_bias_sigma) * g_on.standard_normal(3)
        if np.any(bias != 0):
            y = y + bias
        if any(self.bias_walk_density):
            step_std = np.asarray(self.bias_walk_density) / math.sqrt(rate)
            steps = g_walk.standard_normal((n, 3)) * step_std
            steps[0] = 0.0
            y = y + np.cumsum(steps, axis=0)
        sigma = self.noise_sigma(rate)
        if np.any(sigma > 0):
            y = y + g_noise.standard_normal((n, 3)) * sigma

        rng_ = np.asarray(self.range)
        if np.any(np.isfinite(rng_)):
            y = np.clip(y, -rng_, rng_)
        lsb = np.asarray(self.lsb)
        if np.any(lsb > 0):
            q = np.where(lsb > 0, lsb, 1.0)
            y = np.where(lsb > 0, np.round(y / q) * q, y)
        return y


@dataclass(frozen=True)
class SensorModel:
    """Error model of a three-channel IMU (gyroscope, accelerometer, magnetometer).

    Attributes
    ----------
    name:
        Preset name or a label.
    gyr:
        Gyroscope errors, rad/s.
    acc:
        Accelerometer errors, m/s².
    mag:
        Magnetometer errors, µT.
    description:
        Where the numbers come from.
    """

    name: str
    gyr: ChannelErrors = field(default_factory=ChannelErrors)
    acc: ChannelErrors = field(default_factory=ChannelErrors)
    mag: ChannelErrors = field(default_factory=ChannelErrors)
    description: str = ""

    @property
    def is_ideal(self) -> bool:
        return self.gyr.is_ideal and self.acc.is_ideal and self.mag.is_ideal

    def with_noise_scale(self, factor: float) -> SensorModel:
        """A copy with the white noise of every channel scaled by ``factor`` (≥ 0; 0 =
        no white noise), see :meth:`ChannelErrors.with_noise_scale`. With the same
        generator the noise realisation is the same draw, scaled, and every other
        error term is unchanged (each term has its own child generator)."""
        f = _noise_factor(factor)
        if f == 1.0:
            return self
        return replace(
            self,
            gyr=self.gyr.with_noise_scale(f),
            acc=self.acc.with_noise_scale(f),
            mag=self.mag.with_noise_scale(f),
            description=f"{self.description}\n\nWhite noise scaled by {f:g}.".lstrip(),
        )

    def apply(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: ArrayLike | None,
        rate: float,
        rng: np.random.Generator,
    ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """Corrupt one sensor's true signals (each (N, 3), sensor frame).

        Three children of ``rng`` are spawned (gyroscope, accelerometer,
        magnetometer) so the channels' errors are independent of each other.

        Returns
        -------
        (gyr rad/s, acc m/s², mag µT or ``None``), each (N, 3).
        """
        g_gyr, g_acc, g_mag = rng.spawn(3)
        out_mag = None if mag is None else self.mag.apply(mag, rate, g_mag)
        return self.gyr.apply(gyr, rate, g_gyr), self.acc.apply(acc, rate, g_acc), out_mag


_DEG = math.pi / 180.0
_ADC_CODES = 2**16
# Time over which a random walk reaches the quoted bias-stability figure (a modelling
# choice: the data sheet gives a 1σ spread, not a walk density).
_STABILITY_HORIZON_S = 3600.0


def ideal() -> SensorModel:
    """No errors at all: the simulator's signals are returned unchanged."""
    return SensorModel(name="ideal", description=inspect.cleandoc(ideal.__doc__ or ""))


def mtx() -> SensorModel:
    """Xsens MTx at its default ranges.

    Source: MTi and MTx User Manual and Technical Documentation, document MT0100P,
    revision N (2009), sections 4.2-4.5, as restated in fusionlab's paper notes
    ("The MTx as a sensor"). Units inside are rad/s, m/s² and µT.

    Gyroscope:

    * range ±1200 °/s (MTx default) and noise density 0.1 °/s/√Hz: the manual's
      specification-amendment table (§4.4);
    * turn-on bias repeatability ±0.5 °/s: as commonly quoted for Xsens MEMS gyros;
      used as the 1σ of ``turn_on_bias_sigma``;
    * bias stability ~1 °/s (1σ over the temperature range): as commonly quoted;
      modelled as a bias random walk whose 1σ reaches 1 °/s after one hour,
      ``bias_walk_density = 1/√3600 °/s/√s`` (a modelling choice, not a data-sheet
      figure).

    Accelerometer:

    * range ±50 m/s² (5 g, default): §4.4;
    * noise density 0.002 m/s²/√Hz and bias stability ~0.02 m/s²: as commonly
      quoted; the bias stability is used both as the turn-on σ and as the one-hour
      1σ of the random walk (``0.02/√3600 m/s²/√s``).

    Magnetometer (1 mGauss = 0.1 µT):

    * range ±750 mGauss = ±75 µT and noise 0.5 mGauss = 0.05 µT (1σ per sample):
      as commonly quoted (``noise_std``); no hard- or soft-iron bias is modelled.

    All channels:

    * misalignment 0.1°: the manual (§4.1.1) gives the non-orthogonality of the
      sensor axes as < 0.1°; modelled as a per-repetition draw of each off-diagonal
      cross-coupling element with σ = 0.1° (the MTx's < 3° housing alignment is left
      to the body model's sensor-to-segment calibration);
    * 16-bit ADCs (as commonly quoted): quantisation step ``2 · range / 2^16``
      (the calibrated output is a float, so this is a bound on the resolution);
    * not modelled: scale-factor error (no figure in the restatement) and the
      bandwidths (gyro ~40 Hz, acc ~30 Hz, mag ~10 Hz, all above the 12.5 Hz
      Nyquist frequency of the paper's 25 Hz).
    """
    gyr_range = 1200.0 * _DEG
    acc_range = 50.0
    mag_range = 75.0
    misalign = 0.1 * _DEG
    return SensorModel(
        name="mtx",
        gyr=ChannelErrors(
            noise_density=0.1 * _DEG,
            turn_on_bias_sigma=0.5 * _DEG,
            bias_walk_density=1.0 * _DEG / math.sqrt(_STABILITY_HORIZON_S),
            cross_coupling_sigma=misalign,
            range=gyr_range,
            lsb=2 * gyr_range / _ADC_CODES,
        ),
        acc=ChannelErrors(
            noise_density=0.002,
            turn_on_bias_sigma=0.02,
            bias_walk_density=0.02 / math.sqrt(_STABILITY_HORIZON_S),
            cross_coupling_sigma=misalign,
            range=acc_range,
            lsb=2 * acc_range / _ADC_CODES,
        ),
        mag=ChannelErrors(
            noise_std=0.05,
            cross_coupling_sigma=misalign,
            range=mag_range,
            lsb=2 * mag_range / _ADC_CODES,
        ),
        description=inspect.cleandoc(mtx.__doc__ or ""),
    )


#: Named error models: ``"ideal"`` (:func:`ideal`) and ``"mtx"`` (:func:`mtx`).
PRESETS: Mapping[str, SensorModel] = MappingProxyType(
    {
        "ideal": ideal(),
        "mtx": mtx(),
    }
)


def get_preset(name: str) -> SensorModel:
    """The preset called ``name``; :class:`ParameterError` naming ``sensor_model`` otherwise."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ParameterError(
            f"sensor_model must be one of {sorted(PRESETS)}, got {name!r}"
        ) from None
