"""Body models: sensor orientations in, segment orientations and joint positions out."""

from .base import BodyModel, Pose

__all__ = ["BodyModel", "Pose"]
