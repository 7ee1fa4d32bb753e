"""Sources of recordings: simulation, file replay, live hardware."""

from .base import Source

__all__ = ["Source"]
