"""File formats: reading frames, writing results, drive logs."""

from ._images import FrameReadError, read_frame, write_frame
from ._logs import (
    LogFormatError,
    TimeSeries,
    TumWriter,
    VelocityWriter,
    read_csv_series,
    read_encoder,
    read_gyro,
    read_truth,
    read_tum,
    read_velocity,
    write_csv_series,
    yaw_quaternion,
)
from ._sources import IMAGE_EXTENSIONS, FrameSource, FrameSourceError, Prefetcher, open_source

__all__ = [
    "FrameReadError",
    "LogFormatError",
    "TimeSeries",
    "TumWriter",
    "VelocityWriter",
    "read_csv_series",
    "read_encoder",
    "read_frame",
    "read_gyro",
    "read_truth",
    "read_tum",
    "read_velocity",
    "write_csv_series",
    "write_frame",
    "yaw_quaternion",
    "IMAGE_EXTENSIONS",
    "FrameSource",
    "FrameSourceError",
    "Prefetcher",
    "open_source",
]
