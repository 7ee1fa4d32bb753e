"""The VQF orientation filters from the ``vqf`` package (2.1.2), as fusionlab estimators.

D. Laidig and T. Seel, "VQF: Highly Accurate IMU Orientation Estimation with Bias
Estimation and Magnetic Disturbance Rejection", Information Fusion 91, 187-204,
2023, doi:10.1016/j.inffus.2022.10.014.

Three variants, each wrapping the package's compiled (C++) implementation:

:class:`Vqf` (``vqf``)
    ``vqf.VQF``: inclination correction from the low-pass filtered accelerometer
    (time constant ``tau_acc``), heading correction from the magnetometer
    (``tau_mag``), gyroscope bias estimation in motion and at rest, rest detection,
    magnetic disturbance rejection.
:class:`VqfBasic` (``vqf-basic``)
    ``vqf.BasicVQF``: the same two corrections without bias estimation, rest
    detection or disturbance rejection.
:class:`VqfOffline` (``vqf-offline``)
    ``vqf.offlineVQF``: the non-causal variant (it filters forwards and backwards
    over the whole recording). Batch only: ``online = False``, ``update`` raises.

Conventions: VQF already uses fusionlab's. Quaternions are (w, x, y, z), Hamilton,
sensor -> earth; the earth frame is ENU in 9D (x east, y north, z up; dlaidig/vqf
documents it) and "z up, heading arbitrary" in 6D; gyroscope rad/s, accelerometer
specific force m/s² (+9.81 on z when level at rest), magnetometer in any unit
(fusionlab's µT pass unchanged). Nothing is converted; arrays are handed over as
C-contiguous float64, as the compiled code requires. The sample time is fixed per
run: ``1 / rate`` for all three sensors.

Timing: VQF's ``update(gyr_k, acc_k[, mag_k])`` integrates ``gyr_k`` and then
corrects with ``acc_k`` (and ``mag_k``), so output ``k`` is the orientation at
sample ``k``, as fusionlab requires. VQF integrates the first gyroscope sample too
(fusionlab's own filters do not); the plugin keeps VQF's behaviour so that its
output is VQF's. The online path calls ``update`` then ``getQuat6D``/``getQuat9D``
per sample; the batch path calls ``updateBatch``, the same compiled loop, and the
two agree to rounding.

Start and ``q0``. VQF has no "set the orientation" call; what it has (a settable
``state`` dict, ``setBiasEstimate``) does not give an honest start from a full
``q0`` either: its low-pass filter is initialised by averaging and its first
accelerometer correction is complete, so the inclination at the first sample is
always the accelerometer's whatever the state says, and in 9D the first
magnetometer sample sets the heading completely (``kMagInit = 1``). The plugin
therefore leaves VQF's state alone and uses ``q0`` only where VQF's own output is
arbitrary:

* 6D (``use_magnetometer=False``), ``q0`` given: VQF's heading reference is the
  arbitrary frame it starts in. The plugin multiplies every output on the left by
  the fixed world-frame rotation about the vertical ``R_z(ψ)``, with ``ψ`` the
  BROAD heading angle of ``q0 ⊗ conj(q_vqf[0])`` (``2 atan2(z, w)``). Then
  ``q_err = q0 ⊗ conj(q_out[0])`` has no heading part: output 0 has ``q0``'s
  heading and VQF's inclination. A rotation about the world vertical changes no
  inclination and no heading *change*, and VQF is equivariant to it, so this is a
  choice of the 6D reference heading and nothing else. ``q0``'s inclination is not
  used: if it disagrees with the first accelerometer sample, ``output[0] != q0`` by
  exactly that inclination difference. (The full correction ``q0 ⊗ conj(q_vqf[0])``
  would tilt the whole world frame by that difference for the entire run, a
  permanent inclination error; it is deliberately not applied.)
* 9D, or ``q0=None``: VQF's output unchanged. In 9D the heading is referenced to
  magnetic north from the first sample on, and a correction would bias it; ``q0``
  is not used at all.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import vqf

from fusionlab import quaternion as quat
from fusionlab.errors import InputDataError
from fusionlab.estimators import Estimator
from fusionlab.validation import check_bool, check_number, check_positive

__all__ = ["Vqf", "VqfBasic", "VqfOffline", "heading_alignment"]

FloatArray = np.ndarray

#: fusionlab parameter name -> VQF parameter name (units are VQF's, named in the suffix)
VQF_PARAMS: dict[str, str] = {
    "tau_acc": "tauAcc",
    "tau_mag": "tauMag",
    "motion_bias_est_enabled": "motionBiasEstEnabled",
    "rest_bias_est_enabled": "restBiasEstEnabled",
    "mag_dist_rejection_enabled": "magDistRejectionEnabled",
    "bias_sigma_init_deg_s": "biasSigmaInit",
    "bias_forgetting_time": "biasForgettingTime",
    "bias_clip_deg_s": "biasClip",
    "bias_sigma_motion_deg_s": "biasSigmaMotion",
    "bias_vertical_forgetting_factor": "biasVerticalForgettingFactor",
    "bias_sigma_rest_deg_s": "biasSigmaRest",
    "rest_min_t": "restMinT",
    "rest_filter_tau": "restFilterTau",
    "rest_th_gyr_deg_s": "restThGyr",
    "rest_th_acc": "restThAcc",
    "mag_current_tau": "magCurrentTau",
    "mag_ref_tau": "magRefTau",
    "mag_norm_th": "magNormTh",
    "mag_dip_th_deg": "magDipTh",
    "mag_new_time": "magNewTime",
    "mag_new_first_time": "magNewFirstTime",
    "mag_new_min_gyr_deg_s": "magNewMinGyr",
    "mag_min_undisturbed_time": "magMinUndisturbedTime",
    "mag_max_rejection_time": "magMaxRejectionTime",
    "mag_rejection_factor": "magRejectionFactor",
}

_BOOLS = ("motion_bias_est_enabled", "rest_bias_est_enabled", "mag_dist_rejection_enabled")
# parameters that may be zero (durations, thresholds that disable a feature at 0)
_MAY_BE_ZERO = (
    "bias_vertical_forgetting_factor",
    "rest_min_t",
    "mag_new_time",
    "mag_new_first_time",
    "mag_new_min_gyr_deg_s",
    "mag_min_undisturbed_time",
    "mag_max_rejection_time",
)


def heading_alignment(q0: FloatArray, q_first: FloatArray) -> FloatArray:
    """The rotation about the world vertical that gives ``q_first`` the heading of ``q0``.

    Parameters
    ----------
    q0, q_first:
        (4,) unit quaternions (w, x, y, z), sensor -> world.

    Returns
    -------
    (4,) ``R_z(ψ)`` with ``ψ = 2 atan2(z, w)`` of ``q0 ⊗ conj(q_first)``. Writing
    that error as ``q_h ⊗ R_z(ψ)`` with ``q_h`` about a horizontal axis,
    ``q0 ⊗ conj(R_z(ψ) ⊗ q_first) = q_h``: no heading error (BROAD's definition)
    remains, and the inclination of ``q_first`` is unchanged.
    """
    err = quat.multiply(q0, quat.conjugate(q_first))
    psi = 2.0 * math.atan2(float(err[3]), float(err[0]))
    return quat.from_rotvec(np.array([0.0, 0.0, psi]))


def _c(a: FloatArray) -> FloatArray:
    return np.ascontiguousarray(a, dtype=np.float64)


class _VqfAdapter(Estimator):
    """Shared logic: run state, the 6D heading alignment, the 9D magnetometer check."""

    use_magnetometer: bool

    def _params(self) -> dict[str, Any]:
        """VQF's parameter dict from this instance's parameters."""
        out: dict[str, Any] = {}
        for name, key in VQF_PARAMS.items():
            if name in self.__dict__:
                value = getattr(self, name)
                out[key] = bool(value) if name in _BOOLS else float(value)
        return out

    def _make_filter(self, ts: float) -> Any:
        raise NotImplementedError  # pragma: no cover - every online subclass defines it

    def _reset(self, rate: float, q0: FloatArray | None) -> None:
        self.q0_ = q0
        self.ts_ = 1.0 / rate
        self.alignment_: FloatArray | None = None
        if self.online:
            self.filter_ = self._make_filter(self.ts_)

    def _need_mag(self, mag: FloatArray | None) -> None:
        if self.use_magnetometer and mag is None:
            raise InputDataError(
                f"{type(self).__name__}(use_magnetometer=True) needs magnetometer samples (mag)"
            )

    def _align_from(self, q_first: FloatArray) -> None:
        """Fix the 6D heading alignment from VQF's first output (see the module docstring)."""
        if self.q0_ is not None and not self.use_magnetometer:
            self.alignment_ = heading_alignment(self.q0_, q_first)

    def _aligned(self, q: FloatArray) -> FloatArray:
        if self.alignment_ is None:
            return q
        return quat.normalize(quat.multiply(self.alignment_, q))

    def _update(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None, first: bool
    ) -> FloatArray:
        self._need_mag(mag)
        f = self.filter_
        if mag is None:
            f.update(_c(gyr), _c(acc))
            q = f.getQuat6D()
        else:
            f.update(_c(gyr), _c(acc), _c(mag))
            q = f.getQuat9D()
        if first:
            self._align_from(q)
        self.quaternion_ = self._aligned(np.asarray(q, dtype=float))
        return self.quaternion_

    def _estimate_batch(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None
    ) -> FloatArray:
        self._need_mag(mag)
        q = self._run_batch(_c(gyr), _c(acc), None if mag is None else _c(mag))
        self._align_from(q[0])
        out = self._aligned(q)
        self.quaternion_ = out[-1].copy()
        return out

    def _run_batch(self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None) -> FloatArray:
        if mag is None:
            return np.asarray(self.filter_.updateBatch(gyr, acc)["quat6D"], dtype=float)
        return np.asarray(self.filter_.updateBatch(gyr, acc, mag)["quat9D"], dtype=float)


class Vqf(_VqfAdapter):
    """VQF, the full filter from ``vqf`` (6D or 9D).

    Laidig & Seel 2023, doi:10.1016/j.inffus.2022.10.014. See the module docstring
    for conventions, timing and the handling of ``q0``. Defaults are VQF's; units
    are VQF's and named in the parameter (``_deg_s`` °/s, ``_deg`` degrees,
    otherwise seconds or as stated), so values carry over from VQF's documentation.

    Parameters
    ----------
    tau_acc:
        Time constant of the accelerometer low-pass filter, s (default 3.0): the
        inclination correction's cut-off is ``√2 / (2π tau_acc)``. Small trusts
        the accelerometer, large the gyroscope.
    tau_mag:
        Time constant of the magnetometer heading correction, s (default 9.0).
    motion_bias_est_enabled:
        Estimate the gyroscope bias during motion from the inclination correction
        (default True).
    rest_bias_est_enabled:
        Detect rest and estimate the gyroscope bias at rest (default True).
    mag_dist_rejection_enabled:
        Detect magnetic disturbances and suspend or slow the heading correction
        during them (default True; 9D only).
    bias_sigma_init_deg_s:
        Initial bias uncertainty (standard deviation), °/s (default 0.5).
    bias_forgetting_time:
        Time for the bias uncertainty to grow from 0 to 0.1 °/s, s (default 100.0).
    bias_clip_deg_s:
        Largest expected gyroscope bias, °/s (default 2.0): clips the estimate and
        the update's error; a larger constant rate is never taken as rest.
    bias_sigma_motion_deg_s:
        Converged bias uncertainty during motion, °/s (default 0.1).
    bias_vertical_forgetting_factor:
        Relative weight of the artificial zero measurement that decays the
        unobservable vertical bias during motion (default 0.0001).
    bias_sigma_rest_deg_s:
        Converged bias uncertainty at rest, °/s (default 0.03).
    rest_min_t:
        Time the signals must stay near their low-pass values before rest is
        detected, s (default 1.5).
    rest_filter_tau:
        Time constant of the rest detection's low-pass filter, s (default 0.5).
    rest_th_gyr_deg_s:
        Rest threshold on the gyroscope deviation, °/s (default 2.0).
    rest_th_acc:
        Rest threshold on the accelerometer deviation, m/s² (default 0.5).
    mag_current_tau:
        Time constant of the low-pass filter on the current field norm and dip, s
        (default 0.05; 0 or negative uses the raw samples).
    mag_ref_tau:
        Time constant of the adaptation of the field reference, s (default 20.0).
    mag_norm_th:
        Disturbance threshold on the field norm, relative to the reference
        (default 0.1).
    mag_dip_th_deg:
        Disturbance threshold on the dip angle, degrees (default 10.0).
    mag_new_time:
        Time after which a different homogeneous field is accepted, s (default 20.0).
    mag_new_first_time:
        The same for the first field, s (default 5.0).
    mag_new_min_gyr_deg_s:
        Only time with an angular rate above this counts towards accepting a new
        field, °/s (default 20.0).
    mag_min_undisturbed_time:
        Time within the thresholds before the field counts as undisturbed again, s
        (default 0.5).
    mag_max_rejection_time:
        Longest full rejection of a disturbance, s (default 60.0); after it the
        heading correction runs slowed by ``mag_rejection_factor``.
    mag_rejection_factor:
        Slow-down of the heading correction during long disturbances (default 2.0).
    use_magnetometer:
        9D (gyro + acc + mag, heading referenced to magnetic north, ``getQuat9D``)
        if True; 6D (``getQuat6D``, heading gyro-only) if False (default).
    """

    def __init__(
        self,
        tau_acc: float = 3.0,
        tau_mag: float = 9.0,
        motion_bias_est_enabled: bool = True,
        rest_bias_est_enabled: bool = True,
        mag_dist_rejection_enabled: bool = True,
        bias_sigma_init_deg_s: float = 0.5,
        bias_forgetting_time: float = 100.0,
        bias_clip_deg_s: float = 2.0,
        bias_sigma_motion_deg_s: float = 0.1,
        bias_vertical_forgetting_factor: float = 0.0001,
        bias_sigma_rest_deg_s: float = 0.03,
        rest_min_t: float = 1.5,
        rest_filter_tau: float = 0.5,
        rest_th_gyr_deg_s: float = 2.0,
        rest_th_acc: float = 0.5,
        mag_current_tau: float = 0.05,
        mag_ref_tau: float = 20.0,
        mag_norm_th: float = 0.1,
        mag_dip_th_deg: float = 10.0,
        mag_new_time: float = 20.0,
        mag_new_first_time: float = 5.0,
        mag_new_min_gyr_deg_s: float = 20.0,
        mag_min_undisturbed_time: float = 0.5,
        mag_max_rejection_time: float = 60.0,
        mag_rejection_factor: float = 2.0,
        use_magnetometer: bool = False,
    ) -> None:
        given = dict(locals())
        for name in VQF_PARAMS:
            value = given[name]
            if name in _BOOLS:
                check_bool(name, value)
            elif name == "mag_current_tau":
                check_number(name, value)
            else:
                check_positive(name, value, allow_zero=name in _MAY_BE_ZERO)
            setattr(self, name, value)
        check_bool("use_magnetometer", use_magnetometer)
        self.use_magnetometer = use_magnetometer
        self.uses_magnetometer = use_magnetometer

    def _make_filter(self, ts: float) -> Any:
        return vqf.VQF(ts, **self._params())

    @property
    def gyro_bias_(self) -> FloatArray:
        """VQF's current gyroscope-bias estimate, rad/s, sensor frame (online path)."""
        return np.array(self.filter_.getBiasEstimate()[0], dtype=float)


class VqfBasic(_VqfAdapter):
    """BasicVQF from ``vqf``: VQF's two corrections, no bias estimation (6D or 9D).

    See the module docstring for conventions, timing and ``q0``.

    Parameters
    ----------
    tau_acc:
        Time constant of the accelerometer low-pass filter, s (default 3.0).
    tau_mag:
        Time constant of the magnetometer heading correction, s (default 9.0).
    use_magnetometer:
        9D (``getQuat9D``) if True; 6D (``getQuat6D``) if False (default).
    """

    def __init__(
        self, tau_acc: float = 3.0, tau_mag: float = 9.0, use_magnetometer: bool = False
    ) -> None:
        check_positive("tau_acc", tau_acc)
        check_positive("tau_mag", tau_mag)
        check_bool("use_magnetometer", use_magnetometer)
        self.tau_acc = tau_acc
        self.tau_mag = tau_mag
        self.use_magnetometer = use_magnetometer
        self.uses_magnetometer = use_magnetometer

    def _make_filter(self, ts: float) -> Any:
        return vqf.BasicVQF(ts, tauAcc=float(self.tau_acc), tauMag=float(self.tau_mag))


class VqfOffline(Vqf):
    """offlineVQF from ``vqf``: VQF's non-causal variant, batch only (6D or 9D).

    The whole recording is processed at once, forwards and backwards, so every
    output uses future samples: the class is ``online = False`` and only
    :meth:`estimate` works (``update`` raises). Parameters, defaults and units are
    those of :class:`Vqf`; see the module docstring for ``q0``.
    """

    online = False

    def _update(
        self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None, first: bool
    ) -> FloatArray:
        raise RuntimeError(
            f"{type(self).__name__} is non-causal (offline) and has no per-sample update; "
            "use estimate() on the whole recording"
        )

    def _run_batch(self, gyr: FloatArray, acc: FloatArray, mag: FloatArray | None) -> FloatArray:
        out = vqf.offlineVQF(gyr, acc, mag, self.ts_, self._params())
        return np.asarray(out["quat6D" if mag is None else "quat9D"], dtype=float)
