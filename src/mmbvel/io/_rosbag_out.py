"""ROS 2 bags out: the tracked velocity, the dead-reckoned odometry, the mount's static transform and diagnostics.

Written with ``rosbags`` (the ``[ros]`` extra), MCAP storage by default, every
message stamped with its frame's time (a bag input's image stamp; a folder's
or a video's own clock otherwise). Topics:

``/mmbvel/twist``        ``geometry_msgs/msg/TwistWithCovarianceStamped``,
                         REP 103 axes (x forward, y left) in ``frame_id``; the
                         6 x 6 row-major covariance holds sigma_u^2,
                         sigma_v^2 and their covariance, the unmeasured axes
                         :data:`UNMEASURED`.
                         A frame without a valid velocity publishes no twist.
``/mmbvel/odom``         ``nav_msgs/msg/Odometry``, ``odom_frame_id`` to
                         ``frame_id``: the dead-reckoned pose (its covariance
                         grown from the velocity's and the heading's
                         variances frame by frame; the heading's grows
                         faster where the yaw rate was bridged across a
                         gyro gap) and the twist.
``/tf_static``           ``tf2_msgs/msg/TFMessage``, once: ``frame_id`` to the
                         sensor's frame, from the mount (offset and rotation).
``/diagnostics``         ``diagnostic_msgs/msg/DiagnosticArray``, every frame:
                         validity, quality and why a frame is not valid.

Velocities are in m/s whatever the run's speed unit.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np

__all__ = ["ROSBAG_STORAGES", "TOPICS", "UNMEASURED", "RosbagWriter", "write_frames_bag"]

#: the variance of an axis the sensor does not measure ((m/s)^2, (rad/s)^2): large, finite
UNMEASURED = 1e6
ROSBAG_STORAGES = ("mcap", "sqlite3")
TOPICS = {"twist": ("/mmbvel/twist", "geometry_msgs/msg/TwistWithCovarianceStamped"),
          "odom": ("/mmbvel/odom", "nav_msgs/msg/Odometry"),
          "tf": ("/tf_static", "tf2_msgs/msg/TFMessage"),
          "diagnostics": ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")}


class RosbagWriter:
    """Write a track's rows as a ROS 2 bag (see the module notes).

    Parameters
    ----------
    path : str or path
        The bag directory to create.
    storage : str
        ``"mcap"`` (default) or ``"sqlite3"``.
    frame_id, odom_frame_id, sensor_frame_id : str
        The vehicle's frame, the odometry's and the sensor's.
    mount : (float, float, float)
        The sensor in ``frame_id``: x, y (m) and yaw (deg), for ``/tf_static``.
    gyro_sigma : float
        For rows without a pose covariance of their own (built by hand):
        the yaw rate's noise, rad/s; the heading's variance grows by
        (gyro_sigma dt)^2 a step (more where :meth:`write` is given a
        larger ``yaw_rate_sigma``: a yaw rate bridged across a gap).
    overwrite : bool
        Replace an existing bag.

    Raises
    ------
    FileExistsError
        When ``path`` exists and ``overwrite`` is False.
    ImportError
        Without rosbags (the message names the extra).
    """

    def __init__(self, path, *, storage: str = "mcap", frame_id: str = "base_link", odom_frame_id: str = "odom",
                 sensor_frame_id: str = "mmbvel_sensor", mount=(0.0, 0.0, 0.0), gyro_sigma: float = 0.002,
                 overwrite: bool = False):
        try:
            from rosbags.rosbag2 import StoragePlugin, Writer
            from rosbags.typesys import Stores, get_typestore
        except ImportError:
            raise ImportError("writing a ROS 2 bag needs rosbags: pip install 'mmbvel[ros]'") from None
        if storage not in ROSBAG_STORAGES:
            raise ValueError(f"storage must be one of {', '.join(ROSBAG_STORAGES)}, got {storage!r}")
        path = Path(path)
        if path.exists():
            if not overwrite:
                raise FileExistsError(f"{path} exists; pass --overwrite to replace it")
            import shutil

            shutil.rmtree(path) if path.is_dir() else path.unlink()
        self.path = path
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(path, version=9, storage_plugin=plugin)
        self._writer.open()
        self._conns = {k: self._writer.add_connection(topic, msgtype, typestore=self.ts)
                       for k, (topic, msgtype) in TOPICS.items()}
        self.frame_id, self.odom_frame_id, self.sensor_frame_id = frame_id, odom_frame_id, sensor_frame_id
        self._mount = mount
        self._tf_written = False
        self._pose_var = [1e-9] * 3  # x, y (m^2), heading (rad^2): known at the start, never exactly
        self._gyro_var = float(gyro_sigma) ** 2
        self._speed = 0.0  # m/s of the last valid row
        self._last_t = None
        self._warm_up()

    def _warm_up(self) -> None:
        """Serialize one of each message once (rosbags compiles its serializers on first use, not in the stream),
        and keep the twist's and the odometry's CDR prefixes for :class:`_FixedCdr`."""
        row = SimpleNamespace(valid=True, status="raw", quality=1.0, reason=None)
        self._diag_prefix = {}
        self._fast = {"twist": _FixedCdr(self.ts, TOPICS["twist"][1], 42, self._stamped_twist),
                      "odom": _FixedCdr(self.ts, TOPICS["odom"][1], 85, self._odometry)}
        for msg, key in ((self._static_tf(0.0), "tf"), (self._diagnostic(0.0, row, None), "diagnostics")):
            self.ts.serialize_cdr(msg, TOPICS[key][1])

    def _stamped_twist(self, t: float, values):
        """The stamped twist of ``values``: the twist's 6 components, then its 36 covariances."""
        V3 = self._t("geometry_msgs/msg/Vector3")
        twist = self._t("geometry_msgs/msg/Twist")(linear=V3(x=values[0], y=values[1], z=values[2]),
                                                   angular=V3(x=values[3], y=values[4], z=values[5]))
        return self._t("geometry_msgs/msg/TwistWithCovarianceStamped")(
            header=self._header(t, self.frame_id),
            twist=self._t("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.asarray(values[6:42])))

    def _odometry(self, t: float, values):
        """The odometry of ``values``: position 3, orientation 4, pose covariance 36, twist 6, its covariance 36."""
        P, Q = self._t("geometry_msgs/msg/Point"), self._t("geometry_msgs/msg/Quaternion")
        pose = self._t("geometry_msgs/msg/Pose")(position=P(x=values[0], y=values[1], z=values[2]),
                                                 orientation=Q(x=values[3], y=values[4], z=values[5], w=values[6]))
        twist = self._stamped_twist(t, values[43:85]).twist
        return self._t("nav_msgs/msg/Odometry")(
            header=self._header(t, self.odom_frame_id), child_frame_id=self.frame_id,
            pose=self._t("geometry_msgs/msg/PoseWithCovariance")(pose=pose, covariance=np.asarray(values[7:43])),
            twist=twist)

    # ------------------------------------------------------------------ messages
    def _t(self, name):
        return self.ts.types[name]

    def _header(self, t: float, frame_id: str):
        sec, ns = _sec_ns(t)
        return self._t("std_msgs/msg/Header")(stamp=self._t("builtin_interfaces/msg/Time")(sec=sec, nanosec=ns),
                                              frame_id=frame_id)

    def _put(self, key: str, t: float, msg) -> None:
        self._put_cdr(key, t, self.ts.serialize_cdr(msg, TOPICS[key][1]))

    def _put_cdr(self, key: str, t: float, data) -> None:
        self._writer.write(self._conns[key], max(0, int(round(t * 1e9))), data)

    def _static_tf(self, t: float):
        x, y, yaw = self._mount
        half = math.radians(yaw) / 2
        tf = self._t("geometry_msgs/msg/TransformStamped")(
            header=self._header(t, self.frame_id), child_frame_id=self.sensor_frame_id,
            transform=self._t("geometry_msgs/msg/Transform")(
                translation=self._t("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=0.0),
                rotation=self._t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))))
        return self._t("tf2_msgs/msg/TFMessage")(transforms=[tf])

    def _diagnostic(self, t: float, row, reason: str | None):
        D = self._t("diagnostic_msgs/msg/DiagnosticStatus")
        KV = self._t("diagnostic_msgs/msg/KeyValue")
        level = D.OK if row.valid else D.WARN
        values = [KV(key="valid", value="true" if row.valid else "false"),
                  KV(key="status", value=str(row.status)),
                  KV(key="quality", value="" if row.quality is None else f"{row.quality:.4f}")]
        status = D(level=bytes([level]) if isinstance(D.OK, bytes) else level, name="mmbvel: velocity",
                   message="valid" if row.valid else (reason or "no estimate"), hardware_id=self.sensor_frame_id,
                   values=values)
        return self._t("diagnostic_msgs/msg/DiagnosticArray")(header=self._header(t, self.frame_id), status=[status])

    def _diagnostic_cdr(self, t: float, row) -> bytes:
        """:meth:`_diagnostic` serialized: rosbags' bytes up to the quality, the last field, kept per kind of row.

        The quality's string is the message's last field, so the bytes before
        it (its alignment included) depend only on the validity, the status and
        the reason; they are serialized once for each and the stamp and the
        quality set in them.
        """
        key = (bool(row.valid), str(row.status), row.reason)
        prefix = self._diag_prefix.get(key)
        if prefix is None:
            if len(self._diag_prefix) >= 64:  # reasons carry numbers: keep the cache small
                self._diag_prefix.clear()
            probe = SimpleNamespace(valid=row.valid, status=row.status, quality=None)
            data = bytes(self.ts.serialize_cdr(self._diagnostic(0.0, probe, row.reason), TOPICS["diagnostics"][1]))
            prefix = self._diag_prefix[key] = bytearray(data[:-5])  # the empty string: its length 1 and a NUL
        quality = b"" if row.quality is None else f"{row.quality:.4f}".encode()
        prefix[4:12] = _STAMP.pack(*_sec_ns(t))
        return bytes(prefix) + struct.pack("<I", len(quality) + 1) + quality + b"\0"

    # ------------------------------------------------------------------ rows
    def write(self, t: float, row, *, mps: float = 1.0, yaw_rate_sigma: float | None = None) -> None:
        """One frame's messages: its twist and odometry when ``row`` is valid, the diagnostics always.

        Parameters
        ----------
        t : float
            The frame's stamp, s.
        row : TrackRow
            The tracker's row (u, v, sigmas in the run's speed unit).
        mps : float
            Metres per second of the run's speed unit.
        yaw_rate_sigma : float, optional
            For a row without a pose covariance of its own: the yaw rate's
            uncertainty over the step (rad/s) when it exceeds the gyro's
            noise, a rate bridged across a gyro gap
            (:func:`mmbvel.tracking.bridged_yaw_rate_sigma`). The tracker's
            rows carry it in their covariance already.

        Notes
        -----
        The odometry's pose covariance is the row's own
        (``sigma_x, sigma_y, cov_xy, sigma_heading``: the tracker's
        :class:`~mmbvel.tracking.PoseCovariance`). A row without one (built
        by hand) grows a simple one: the heading's variance by
        ``(sigma_r dt)^2`` a step, and the position's by the velocity's and,
        across the direction of travel, by ``(U dt)^2`` times the heading's.
        """
        if not self._tf_written:
            self._put("tf", t, self._static_tf(t))
            self._tf_written = True
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        twist = [0.0] * 42  # linear xyz, angular xyz, the 6 x 6 covariance (plain floats: cheaper than arrays here)
        if row.valid:
            u, v = row.u * mps, row.v * mps
            su, sv = max(row.sigma_u * mps, 1e-6), max(row.sigma_v * mps, 1e-6)
            twist[0], twist[1] = u, v
            twist[6], twist[13] = su**2, sv**2
            # the covariance of u and v, kept inside what the sigmas allow
            lim = 0.999 * su * sv
            twist[7] = twist[12] = min(max((row.cov_uv or 0.0) * mps * mps, -lim), lim)
            twist[20] = twist[27] = twist[34] = twist[41] = UNMEASURED
            self._put_cdr("twist", t, self._fast["twist"].encode(t, twist))
        else:
            for k in (6, 13, 20, 27, 34, 41):
                twist[k] = UNMEASURED
        half = row.heading / 2
        pose = [float(row.x), float(row.y), 0.0, 0.0, 0.0, math.sin(half), math.cos(half)] + [0.0] * 36
        own = (getattr(row, "sigma_x", None), getattr(row, "sigma_y", None), getattr(row, "cov_xy", None),
               getattr(row, "sigma_heading", None))
        if None not in own:  # the tracker's pose covariance
            pose[7], pose[14], pose[42] = own[0] ** 2 + 1e-9, own[1] ** 2 + 1e-9, own[3] ** 2 + 1e-9
            lim = 0.999 * own[0] * own[1]
            pose[8] = pose[13] = min(max(own[2], -lim), lim)
        else:
            pose[7], pose[14], pose[42] = self._simple_pose_var(dt, row, twist, mps, yaw_rate_sigma)
        pose[21] = pose[28] = pose[35] = UNMEASURED
        self._put_cdr("odom", t, self._fast["odom"].encode(t, pose + twist))
        self._put_cdr("diagnostics", t, self._diagnostic_cdr(t, row))

    def _simple_pose_var(self, dt: float, row, twist, mps: float, yaw_rate_sigma) -> list:
        """A hand-built row's pose variances (x, y, heading), grown by :meth:`write`'s simple model from the last."""
        rate_var = self._gyro_var if yaw_rate_sigma is None else max(self._gyro_var, float(yaw_rate_sigma) ** 2)
        var = self._pose_var
        var[2] += rate_var * dt**2
        if row.valid:
            self._speed = math.hypot(row.u, row.v) * mps  # held through invalid rows, as the dead reckoning holds it
        c, s = math.cos(row.heading), math.sin(row.heading)
        across = (self._speed * dt) ** 2 * var[2]
        var[0] += s * s * across
        var[1] += c * c * across
        if row.valid:  # the velocity's variance over the step, in the world frame
            var[0] += (c * c * twist[6] + s * s * twist[13]) * dt**2
            var[1] += (s * s * twist[6] + c * c * twist[13]) * dt**2
        return var

    def close(self) -> None:
        """Close the bag (its metadata written); safe to call twice."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _FixedCdr:
    """CDR of a message whose layout is fixed: a header (stamp, fixed strings), then ``n`` float64s.

    The bytes before the float64s are rosbags' own serialization of the
    message; :meth:`encode` sets the stamp in them and appends the values,
    which is what rosbags would write (checked at construction, with
    rosbags' serializer kept in use if it ever is not).

    Parameters
    ----------
    ts : rosbags typestore
    msgtype : str
    n : int
        The message's float64 values, all after its strings.
    build : callable
        ``build(t, values) -> message``.
    """

    def __init__(self, ts, msgtype: str, n: int, build):
        self._ts, self._msgtype, self._build = ts, msgtype, build
        probe = [k / 7.0 for k in range(1, n + 1)]
        data = bytes(ts.serialize_cdr(build(12.25, probe), msgtype))
        self._prefix = bytearray(data[:len(data) - 8 * n])
        self._values = struct.Struct(f"<{n}d")
        self._exact = self._pack(12.25, probe) == data

    def encode(self, t: float, values) -> bytes:
        """The message of stamp ``t`` and ``values`` (length ``n``), serialized."""
        if self._exact:
            return self._pack(t, values)
        return self._ts.serialize_cdr(self._build(t, values), self._msgtype)

    def _pack(self, t: float, values) -> bytes:
        self._prefix[4:12] = _STAMP.pack(*_sec_ns(t))
        return bytes(self._prefix) + self._values.pack(*values)


_STAMP = struct.Struct("<iI")  # a header's stamp, right after the CDR's 4-byte encapsulation


def _sec_ns(t: float) -> tuple[int, int]:
    """A stamp of ``t`` seconds: whole seconds and nanoseconds."""
    sec = math.floor(t)
    return int(sec), min(int(round((t - sec) * 1e9)), 999_999_999)


def write_frames_bag(path, frames, gyro=None, *, t0: float = 0.0, image_topic: str = "/mmbvel/image_raw",
                     imu_topic: str = "/imu", frame_id: str = "mmbvel_sensor", storage: str = "mcap") -> int:
    """A ROS 2 bag of camera frames (``sensor_msgs/msg/Image``, mono8 or mono16) and a gyro (``sensor_msgs/msg/Imu``).

    Parameters
    ----------
    path : str or path
        The bag directory to create (must not exist).
    frames : iterable of (float, ndarray)
        ``(t, frame)``: seconds and a grey uint8 or uint16 frame.
    gyro : mapping, optional
        ``{"t", "yaw_rate"}`` (s, rad/s), written as the IMU's angular_velocity.z.
    t0 : float
        Added to every time for the stamps (the ROS clock of t = 0).

    Returns
    -------
    int
        Images written.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types

    def header(t):
        sec = math.floor(t)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=int(sec), nanosec=min(int(round((t - sec) * 1e9)), 999_999_999)), frame_id=frame_id)

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    n = 0
    with Writer(Path(path), version=9, storage_plugin=plugin) as w:
        img = w.add_connection(image_topic, "sensor_msgs/msg/Image", typestore=ts)
        for t, frame in frames:
            f = np.ascontiguousarray(frame)
            wide = f.dtype == np.uint16
            data = f.astype("<u2").view(np.uint8) if wide else f.astype(np.uint8)
            msg = T["sensor_msgs/msg/Image"](header=header(t0 + t), height=f.shape[0], width=f.shape[1],
                                             encoding="mono16" if wide else "mono8", is_bigendian=0,
                                             step=f.shape[1] * (2 if wide else 1), data=data.reshape(-1))
            w.write(img, int(round((t0 + t) * 1e9)), ts.serialize_cdr(msg, "sensor_msgs/msg/Image"))
            n += 1
        if gyro is not None:
            imu = w.add_connection(imu_topic, "sensor_msgs/msg/Imu", typestore=ts)
            V, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
            unknown = np.zeros(9)
            unknown[0] = -1.0  # REP 145: no orientation estimate
            for t, wz in zip(gyro["t"], gyro["yaw_rate"]):
                msg = T["sensor_msgs/msg/Imu"](
                    header=header(t0 + float(t)), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=unknown, angular_velocity=V(x=0.0, y=0.0, z=float(wz)),
                    angular_velocity_covariance=np.zeros(9), linear_acceleration=V(x=0.0, y=0.0, z=0.0),
                    linear_acceleration_covariance=unknown)
                w.write(imu, int(round((t0 + float(t)) * 1e9)), ts.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    return n

