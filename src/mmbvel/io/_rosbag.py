"""ROS 2 bags as inputs: the frames of an image topic and the yaw rate of an IMU topic, read with ``rosbags``.

A bag is a directory with ``metadata.yaml`` or a bare ``.mcap`` / ``.db3``
file; ``rosbags`` (pure Python, the ``[ros]`` extra) reads both, with its own
type store: no ROS installation is needed. Images are
``sensor_msgs/msg/Image`` (grey, colour, a colour camera's raw Bayer mosaic
and YUV: see :data:`ENCODINGS`) or ``sensor_msgs/msg/CompressedImage``
(png, jpeg), each read as grey; a frame's time is its
``header.stamp``, a zero stamp falling back to the bag's receive time; an
IMU topic's samples keep their stamps too, on the same clock.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ._png import PNG_SIGNATURE, decode_grey_png
from ._sources import FrameSource, FrameSourceError

__all__ = ["BAG_SUFFIXES", "ENCODINGS", "IMAGE_TYPES", "RosbagSource", "decode_image", "is_rosbag", "read_imu_yaw_rate"]

#: bare bag files by their suffix
BAG_SUFFIXES = (".mcap", ".db3")
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
IMU_TYPE = "sensor_msgs/msg/Imu"


class _Encoding(NamedTuple):
    """How a ``sensor_msgs/msg/Image`` encoding's bytes become a grey frame: ``kind`` (``"grey"``, ``"colour"``,
    ``"bayer"``, ``"luma"``), bytes a sample (1 or 2) and the bytes a pixel takes in a row; ``convert`` a colour
    one's OpenCV conversion to grey, by name (``cv2`` is imported when a frame is decoded); ``offset`` the luma's
    byte in a pixel pair (YUV 4:2:2), or the parity of ``i + j`` at a Bayer cell's green sites."""

    kind: str
    depth: int
    row_bytes: int
    convert: str | None = None
    offset: int = 0


def _encodings() -> dict:
    out = {"mono8": _Encoding("grey", 1, 1), "8uc1": _Encoding("grey", 1, 1),
           "mono16": _Encoding("grey", 2, 2), "16uc1": _Encoding("grey", 2, 2)}
    for name in ("rgb", "bgr", "rgba", "bgra"):
        for depth in (1, 2):
            out[f"{name}{8 * depth}"] = _Encoding("colour", depth, len(name) * depth, f"COLOR_{name.upper()}2GRAY")
    out["8uc3"], out["8uc4"] = out["bgr8"], out["bgra8"]  # OpenCV's own order
    # a colour camera's raw Bayer mosaic, named by its 2 x 2 cell's colours row by row (see _bayer_grey)
    for name in ("rggb", "bggr", "gbrg", "grbg"):
        for depth in (1, 2):
            out[f"bayer_{name}{8 * depth}"] = _Encoding("bayer", depth, depth, offset=0 if name[0] == "g" else 1)
    # YUV 4:2:2, two bytes a pixel: the luma is the grey frame (UYVY: every second byte from the second; YUYV
    # from the first); NV21 and NV24: the luma plane's rows come first
    for name, offset in (("yuv422", 1), ("uyvy", 1), ("yuv422_yuy2", 0), ("yuyv", 0)):
        out[name] = _Encoding("luma", 1, 2, offset=offset)
    for name in ("nv21", "nv24"):
        out[name] = _Encoding("grey", 1, 1)
    return out


#: the ``sensor_msgs/msg/Image`` encodings read (by their lower-case name), each as a grey frame
ENCODINGS = _encodings()
_READ = ("mono8, mono16, 8UC1, 16UC1, rgb8, bgr8, rgba8, bgra8 (and their 16-bit kin), 8UC3, 8UC4, "
         "bayer_rggb8, bayer_bggr8, bayer_gbrg8, bayer_grbg8 (and 16), yuv422 (uyvy), yuv422_yuy2 (yuyv), nv21, nv24")


def is_rosbag(path) -> bool:
    """Whether ``path`` is a ROS 2 bag: a directory with metadata.yaml, or a .mcap / .db3 file."""
    p = Path(path)
    return (p.is_dir() and (p / "metadata.yaml").is_file()) or (p.is_file() and p.suffix.lower() in BAG_SUFFIXES)


def _reader(path):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise FrameSourceError("reading a ROS 2 bag needs rosbags: pip install 'mmbvel[ros]'") from None
    try:
        reader = AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own errors for a bag it cannot open
        raise FrameSourceError(f"cannot open {str(path)!r} as a ROS 2 bag: {exc}") from None
    return reader


def _pick_topic(reader, topic: str | None, types, what: str, flag: str):
    """The connection of ``topic``, or of the bag's only topic of ``types``; a FrameSourceError naming them else."""
    listing = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
    if topic is not None:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise FrameSourceError(f"the bag has no topic {topic!r}; its topics: {listing}")
        if conns[0].msgtype not in types:
            raise FrameSourceError(f"{flag} {topic!r} is a {conns[0].msgtype}, not {' or '.join(types)}")
        return conns
    conns = [c for c in reader.connections if c.msgtype in types]
    topics = sorted({c.topic for c in conns})
    if not topics:
        raise FrameSourceError(f"the bag has no {what} topic ({' or '.join(types)}); its topics: {listing}")
    if len(topics) > 1:
        raise FrameSourceError(f"the bag has {len(topics)} {what} topics ({', '.join(topics)}): name one with {flag}")
    return conns


def _stamp(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _cdr_stamp(raw) -> float:
    """The header stamp of a CDR-serialised message that starts with a ``std_msgs/msg/Header`` (0.0 if too short).

    After the 4-byte encapsulation (its second byte 1 for little-endian) come
    the stamp's int32 seconds and uint32 nanoseconds.
    """
    import struct

    if len(raw) < 12:
        return 0.0
    sec, nsec = struct.unpack_from("<iI" if raw[1] == 1 else ">iI", raw, 4)
    return float(sec) + 1e-9 * float(nsec)


def decode_image(msg, msgtype: str) -> np.ndarray:
    """A grey frame from a ``sensor_msgs`` Image or CompressedImage message (uint8, or uint16 for 16-bit data).

    Colour is converted to grey (OpenCV's weights), a raw Bayer mosaic
    read at full resolution with its four sites scaled alike
    (:func:`_bayer_grey`), YUV by its luma; 16-bit data stays 16-bit.

    Raises
    ------
    ValueError
        For an encoding or format it does not read, or data of the wrong size.
    """
    import cv2

    if msgtype.endswith("CompressedImage"):
        if not _compressed_readable(msg):
            raise ValueError(f"compressed format {msg.format!r} is not png or jpeg")
        data = np.frombuffer(bytes(msg.data), np.uint8)
        img = decode_grey_png(data)  # a grey PNG without OpenCV; None: anything else
        if img is not None:
            return img
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"the {msg.format} data does not decode")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
        return img
    enc = str(msg.encoding).lower()
    spec = ENCODINGS.get(enc)
    if spec is None:
        raise ValueError(f"image encoding {msg.encoding!r} is not one this reader takes: {_READ}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if h <= 0 or w <= 0 or data.size < h * step:
        raise ValueError(f"{data.size} bytes of data for a {w} x {h} image with {step} bytes a row")
    need = w * spec.row_bytes
    if step < need:
        raise ValueError(f"a row of {step} bytes is too short for {w} pixels of {enc} ({need} bytes)")
    rows = data[: h * step].reshape(h, step)[:, :need]
    if spec.kind == "luma":
        return np.ascontiguousarray(rows[:, spec.offset::2])
    if spec.depth == 2:
        img = np.ascontiguousarray(rows).view(">u2" if msg.is_bigendian else "<u2").astype(np.uint16)
    else:
        img = np.ascontiguousarray(rows)
    if spec.kind == "grey":
        return img
    if spec.kind == "bayer":
        return _bayer_grey(img, spec.offset)
    return cv2.cvtColor(img.reshape(h, w, spec.row_bytes // spec.depth), getattr(cv2, spec.convert))


#: the first bytes of a PNG and of a JPEG file
_MAGIC = (PNG_SIGNATURE, b"\xff\xd8\xff")


def _compressed_readable(msg) -> bool:
    """Whether a CompressedImage holds png or jpeg data: its format says so (``"png"``, ``"jpeg"``, ``"bgr8; jpeg
    compressed bgr8"``), or its format is empty or unknown (some drivers leave it so) and its bytes begin as a
    PNG's or a JPEG's do. A depth image's ``compressedDepth`` (a header before the PNG) is not a camera frame."""
    fmt = str(msg.format).lower()
    if "compresseddepth" in fmt:
        return False
    if any(k in fmt for k in ("png", "jpeg", "jpg")):
        return True
    head = bytes(np.asarray(msg.data, dtype=np.uint8)[:8])
    return any(head.startswith(m) for m in _MAGIC)


def _bayer_grey(raw: np.ndarray, green: int) -> np.ndarray:
    """A raw Bayer mosaic as one grey frame at its full resolution: each of the 2 x 2 cell's four sites scaled to
    the mean of the green sites (those where ``(i + j) % 2 == green``), rounded to the mosaic's integer type.

    A grey road's colours differ only by the sensor's gains, which this
    undoes exactly, and the grey level is the green channel's; demosaicing
    would interpolate the texture the blur is measured on (on a rendered
    drive, u read 0.27-0.29 % off the grey frames' after OpenCV's
    demosaicing to grey, 0.16 % after this: single frames of sensor gains
    0.55, 1 and 0.7, whose own error is about 0.3 %). Colour in view (a
    yellow line) leaves a faint 2 x 2 pattern there.
    """
    x = raw.astype(np.float32)
    sites = {(i, j): x[i::2, j::2] for i in (0, 1) for j in (0, 1)}  # views of x
    means = {ij: float(site.mean()) for ij, site in sites.items() if site.size}
    greens = [m for (i, j), m in means.items() if (i + j) % 2 == green]
    ref = float(np.mean(greens)) if greens else 0.0
    if ref > 0:
        for ij, m in means.items():
            if m > 0:
                sites[ij] *= ref / m
    top = float(np.iinfo(raw.dtype).max)
    return np.clip(np.rint(x), 0.0, top).astype(raw.dtype)


class RosbagSource(FrameSource):
    """The frames of one image topic of a ROS 2 bag, timed by their stamps (see the module notes).

    Parameters
    ----------
    path : str or path
        The bag (a directory, or a .mcap / .db3 file).
    image_topic : str, optional
        The topic; by default the bag's only image topic.
    fps : float, optional
        The frame rate the estimator assumes between frames; by default the
        median interval of the stamps.

    Attributes
    ----------
    topic, msgtype : str
    t0 : float
        The first image's stamp (s, the ROS clock).
    warnings : list of str
        What the reading noticed (zero stamps taken from the receive time).
    """

    kind = "rosbag"

    def __init__(self, path, image_topic: str | None = None, fps: float | None = None):
        self._reader = _reader(path)
        try:
            conns = _pick_topic(self._reader, image_topic, IMAGE_TYPES, "image", "--image-topic")
            self._conns = conns
            self.topic, self.msgtype = conns[0].topic, conns[0].msgtype
            total = sum(c.msgcount for c in conns)
            self.warnings = []
            self._stamps = self._read_stamps()
        except BaseException:
            self._reader.close()
            raise
        if not self._stamps:
            self._reader.close()
            raise FrameSourceError(f"the bag's topic {self.topic!r} holds no messages")
        self.t0 = self._stamps[0]
        if fps is None:
            d = np.diff(self._stamps)
            d = d[d > 0]
            fps = 1.0 / float(np.median(d)) if d.size else 30.0
        super().__init__(str(path), fps, total)

    def _read_stamps(self) -> list:
        """Every frame's time: the header stamp, or the receive time for a zero stamp (warned once).

        The stamp is read from the message's first bytes (:func:`_cdr_stamp`),
        so that opening a bag does not decode every image once more; the
        first message is decoded whole, to check its encoding.
        """
        stamps, zero = [], 0
        for conn, t_recv, raw in self._reader.messages(connections=self._conns):
            if not stamps:
                try:
                    first = self._reader.deserialize(raw, conn.msgtype)
                except Exception:  # a corrupt first message: its frame fails later, as any corrupt one does
                    first = None
                if first is not None:
                    self._check_format(first, conn.msgtype)
            t = _cdr_stamp(raw)
            if t == 0.0:
                zero += 1
                t = 1e-9 * t_recv
            stamps.append(t)
        if zero:
            self.warnings.append(f"{zero} of {len(stamps)} images on {self.topic} have a zero header stamp: timed by "
                                 "the bag's receive time instead")
        return stamps

    def _check_format(self, msg, msgtype: str) -> None:
        """An encoding or compressed format this reader does not take stops here, naming the topic."""
        fmt = str(msg.format).lower() if msgtype.endswith("CompressedImage") else str(msg.encoding).lower()
        ok = _compressed_readable(msg) if msgtype.endswith("CompressedImage") else fmt in ENCODINGS
        if not ok:
            kinds = "png or jpeg" if msgtype.endswith("CompressedImage") else _READ
            raise FrameSourceError(f"{self.topic} ({msgtype}): {'format' if 'Compressed' in msgtype else 'encoding'} "
                                   f"{fmt!r} is not supported ({kinds})")

    def label(self, index: int) -> str:
        return f"image {index} of {self.topic}"

    def close(self) -> None:
        """Close the bag; safe to call twice."""
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __iter__(self):
        for k, (conn, _t, raw) in enumerate(self._reader.messages(connections=self._conns)):
            t = self._stamps[k]
            try:
                frame = decode_image(self._reader.deserialize(raw, conn.msgtype), conn.msgtype)
            except Exception as exc:  # a corrupt or unreadable message: no frame, the stream goes on
                yield k, t, None, f"cannot read the message: {exc}"
                continue
            yield k, t, frame, None


def read_imu_yaw_rate(path, imu_topic: str | None) -> dict:
    """The yaw rate (``angular_velocity.z``, rad/s) of a bag's ``sensor_msgs/msg/Imu`` topic, by its stamps.

    Returns
    -------
    dict
        ``t`` (s, the stamps), ``yaw_rate``.

    Raises
    ------
    FrameSourceError
        For a bag without that topic (or with several IMU topics and none
        named), or with fewer than two readable samples.
    """
    reader = _reader(path)
    try:
        conns = _pick_topic(reader, imu_topic, (IMU_TYPE,), "IMU", "--imu-topic")
        t, w = [], []
        for conn, t_recv, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:
                continue
            stamp = _stamp(msg.header) or 1e-9 * t_recv
            z = float(msg.angular_velocity.z)
            if math.isfinite(z):
                t.append(stamp)
                w.append(z)
    finally:
        reader.close()
    if len(t) < 2:
        raise FrameSourceError(f"the IMU topic {conns[0].topic!r} has fewer than two readable samples")
    order = np.argsort(t, kind="stable")
    t, w = np.asarray(t)[order], np.asarray(w)[order]
    keep = np.concatenate(([True], np.diff(t) > 0))
    return {"t": t[keep], "yaw_rate": w[keep]}
