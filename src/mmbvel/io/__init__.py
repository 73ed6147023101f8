"""File formats: reading frames, writing results."""

from ._images import FrameReadError, read_frame, write_frame

__all__ = ["FrameReadError", "read_frame", "write_frame"]
