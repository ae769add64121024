"""One exception root for everything viewgrasp raises on purpose.

Every message says what was wrong and what would have been valid, so the CLI can print it as is.
"""

from __future__ import annotations


class ViewgraspError(Exception):
    """Root of all errors raised by viewgrasp for bad input or impossible requests."""


class ConfigError(ViewgraspError, ValueError):
    """A configuration value is out of range or of the wrong kind."""


class UnknownObjectError(ViewgraspError, KeyError):
    """An object name is neither in the catalogue nor a path to a mesh file."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class MeshError(ViewgraspError):
    """A mesh file is missing, unreadable, empty, or not in metres."""


class PerceptionError(ViewgraspError):
    """A depth image or point cloud cannot be processed (empty, degenerate)."""


class FrameError(ViewgraspError, ValueError):
    """A depth frame, camera matrix or camera pose that cannot be used (shape, unit, not rigid)."""


class DepthUnitError(FrameError):
    """A depth image that is not in metres as given (an integer image without ``depth_scale``,
    or a median return no depth camera gives): its source's unit is wrong, not its content."""
