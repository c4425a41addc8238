"""The front end's error and warning types (no OpenCV, no JAX)."""
from __future__ import annotations

__all__ = ["VisionError", "VisionWarning"]


class VisionError(ValueError):
    """A frame source or a frame that cannot be used (the message names the path)."""


class VisionWarning(UserWarning):
    """Something in the input was skipped or guessed (non-image files, several objects)."""
