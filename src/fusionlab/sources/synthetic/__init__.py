"""The ``synthetic-arm`` source: simulated IMUs on a two-segment arm, with ground truth.

* :mod:`.motion` — segment-orientation trajectories (:data:`MOTIONS`);
* :mod:`.simulator` — motion and sensor mounting to ideal IMU signals and truth;
* :mod:`.sensor_model` — the IMU error model and its presets (:data:`PRESETS`);
* :mod:`.subjects` — simulated subjects' segment lengths (:data:`SUBJECTS`);
* :mod:`.source` — :class:`SyntheticArmSource`, the scenario-facing wrapper.
"""

from .motion import MOTIONS, Motion, make_motion
from .sensor_model import PRESETS, ChannelErrors, SensorModel, get_preset
from .simulator import SensorMount, apply_sensor_model, default_mounts, simulate_arm, simulate_ideal
from .source import SyntheticArmSource
from .subjects import SUBJECTS, Subject

__all__ = [
    "MOTIONS",
    "PRESETS",
    "SUBJECTS",
    "ChannelErrors",
    "Motion",
    "SensorModel",
    "SensorMount",
    "Subject",
    "SyntheticArmSource",
    "apply_sensor_model",
    "default_mounts",
    "get_preset",
    "make_motion",
    "simulate_arm",
    "simulate_ideal",
]
