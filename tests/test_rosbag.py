"""ROS 2 bags in: the frames of an image topic and the yaw rate of an IMU topic, in bags written with rosbags."""

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")

from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from mmbvel.cli.main import main  # noqa: E402
from mmbvel.io import decode_image, read_frame, read_gyro, read_velocity  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)
T0 = 1_700_000_000.25  # the ROS clock at the first frame, s


def _header(t, frame_id="mmbvel"):
    sec = int(t)
    return TS.types["std_msgs/msg/Header"](stamp=TS.types["builtin_interfaces/msg/Time"](
        sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=frame_id)


def _image(frame, t, encoding="mono8"):
    Image = TS.types["sensor_msgs/msg/Image"]
    data = frame
    if encoding in ("rgb8", "bgr8"):
        data = np.repeat(frame[:, :, None], 3, axis=2)
    elif encoding == "mono16":
        data = (frame.astype(np.uint16) * 257).astype("<u2").view(np.uint8)
    elif encoding in ("yuv422", "yuv422_yuy2"):  # the luma, with the chroma grey (128)
        data = np.full(frame.shape + (2,), 128, np.uint8)
        data[:, :, 1 if encoding == "yuv422" else 0] = frame
    elif encoding == "nv21":  # the luma plane, then the chroma's half-height plane
        data = np.concatenate([frame, np.full((frame.shape[0] // 2, frame.shape[1]), 128, np.uint8)])
    h, w = frame.shape
    step = w if encoding == "nv21" else data.reshape(h, -1).shape[1]
    return Image(header=_header(t), height=h, width=w, encoding=encoding, is_bigendian=0, step=step,
                 data=np.ascontiguousarray(data).reshape(-1).view(np.uint8))


def _compressed(frame, t):
    import cv2

    ok, buf = cv2.imencode(".png", frame)
    return TS.types["sensor_msgs/msg/CompressedImage"](header=_header(t), format="png", data=buf.reshape(-1))


def _imu(t, wz):
    Q, V = TS.types["geometry_msgs/msg/Quaternion"], TS.types["geometry_msgs/msg/Vector3"]
    return TS.types["sensor_msgs/msg/Imu"](
        header=_header(t), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
        angular_velocity=V(x=0.0, y=0.0, z=wz), angular_velocity_covariance=np.zeros(9),
        linear_acceleration=V(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=np.zeros(9))


def _write_bag(path, topics, storage=StoragePlugin.MCAP):
    """topics: {name: (msgtype, [(t, msg or raw bytes), ...])}."""
    with Writer(path, version=9, storage_plugin=storage) as w:
        for name, (msgtype, items) in topics.items():
            conn = w.add_connection(name, msgtype, typestore=TS)
            for t, msg in items:
                raw = msg if isinstance(msg, bytes) else TS.serialize_cdr(msg, msgtype)
                w.write(conn, int(round(t * 1e9)), raw)


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    root = tmp_path_factory.mktemp("bagdrive")
    assert main(["simulate-drive", "--scenario", "circle1", "--duration", "0.5", "--size", "128x96",
                 "--half-stroke", "20", "--out", str(root / "d")]) == 0
    frames = [read_frame(p) for p in sorted((root / "d" / "frames").glob("*.png"))]
    gyro = read_gyro(root / "d" / "gyro.csv")
    return root, frames, gyro


def _track(tmp_path, name, *args):
    out = tmp_path / name
    status = main(["track", *map(str, args), "--vc", f"{25 / 3.6:.9g}", "-o", str(out)])
    return status, (read_velocity(out / "velocity.csv") if (out / "velocity.csv").exists() else None)


def test_a_bag_tracks_as_its_frames_and_gyro_do(drive, tmp_path, capsys):
    root, frames, gyro = drive
    images = [(T0 + k / 30, _image(f, T0 + k / 30)) for k, f in enumerate(frames)]
    imu = [(T0 + t, _imu(T0 + t, float(w))) for t, w in zip(gyro["t"], gyro["yaw_rate"])]
    bag = tmp_path / "bag"
    _write_bag(bag, {"/cam/image_raw": ("sensor_msgs/msg/Image", images), "/imu": ("sensor_msgs/msg/Imu", imu)})
    status, from_bag = _track(tmp_path, "bag_out", bag, "--imu-topic", "/imu")
    assert status == 0
    err = capsys.readouterr().err
    assert "ROS 2 bag" in err and "/cam/image_raw" in err
    status, from_folder = _track(tmp_path, "folder_out", root / "d" / "frames", "--gyro", root / "d" / "gyro.csv",
                                 "--fps", "30")
    assert status == 0
    np.testing.assert_allclose(from_bag["t"], T0 + from_folder["t"], atol=2e-6)  # the images' stamps
    ok = from_folder["valid"] > 0
    assert ok.sum() >= 10 and np.array_equal(from_bag["valid"], from_folder["valid"])
    np.testing.assert_allclose(from_bag["u"][ok], from_folder["u"][ok], rtol=1e-9)
    np.testing.assert_allclose(from_bag["v"][ok], from_folder["v"][ok], rtol=1e-9, atol=1e-12)
    # the yaw rate came from the IMU: the dead-reckoned distances agree
    np.testing.assert_allclose(from_bag["distance_m"], from_folder["distance_m"], rtol=1e-5, atol=2e-6)


@pytest.mark.parametrize("encoding", ["mono8", "mono16", "rgb8", "bgr8", "png", "yuv422", "yuv422_yuy2", "nv21"])
def test_every_image_encoding_decodes_to_the_frame(drive, encoding):
    frame = drive[1][0]
    if encoding == "png":
        msg, msgtype = _compressed(frame, T0), "sensor_msgs/msg/CompressedImage"
    else:
        msg, msgtype = _image(frame, T0, encoding), "sensor_msgs/msg/Image"
    raw = TS.serialize_cdr(msg, msgtype)
    got = decode_image(TS.deserialize_cdr(raw, msgtype), msgtype)
    want = frame.astype(np.uint16) * 257 if encoding == "mono16" else frame
    assert got.dtype == want.dtype and np.array_equal(got, want)


GAINS = {"r": 0.55, "g": 1.0, "b": 0.7}  # a colour sensor's raw gains (before white balance)


def _mosaic(grey, pattern, depth=8):
    """A colour camera's raw Bayer mosaic of a grey scene: each site the grey level times its colour's gain;
    ``pattern`` names the 2 x 2 cell's colours row by row (ROS's names)."""
    top = 255 if depth == 8 else 65535
    x = grey.astype(float) * (1 if depth == 8 else 257)
    out = np.empty(grey.shape, float)
    for k, c in enumerate(pattern):
        i, j = divmod(k, 2)
        out[i::2, j::2] = x[i::2, j::2] * GAINS[c]
    return np.clip(np.rint(out), 0, top).astype(np.uint8 if depth == 8 else np.uint16)


def _bayer_image(raw, t, pattern, depth=8):
    h, w = raw.shape
    data = raw.astype("<u2").view(np.uint8) if depth == 16 else raw
    return TS.types["sensor_msgs/msg/Image"](header=_header(t), height=h, width=w, encoding=f"bayer_{pattern}{depth}",
                                             is_bigendian=0, step=w * depth // 8,
                                             data=np.ascontiguousarray(data).reshape(-1))


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
@pytest.mark.parametrize("depth", [8, 16])
def test_a_bayer_mosaic_of_a_grey_scene_reads_as_the_grey_frame(drive, pattern, depth):
    """The sensor's gains undone site by site: the grey frame back to within the mosaic's rounding (an
    interpolating demosaic would smooth the texture by several grey levels)."""
    frame = drive[1][0]
    msg = _bayer_image(_mosaic(frame, pattern, depth), T0, pattern, depth)
    raw = TS.serialize_cdr(msg, "sensor_msgs/msg/Image")
    got = decode_image(TS.deserialize_cdr(raw, "sensor_msgs/msg/Image"), "sensor_msgs/msg/Image")
    assert got.shape == frame.shape and got.dtype == (np.uint16 if depth == 16 else np.uint8)
    scale = 257.0 if depth == 16 else 1.0
    err = np.abs(got / scale - frame)
    assert err.max() <= 2.5 and err.mean() < 0.6


def test_a_bag_of_bayer_frames_tracks_as_its_grey_frames_do(drive, tmp_path, capsys):
    """A colour camera's raw frames of the grey road (the sensor's gains on each site) read the speeds of the
    grey frames, within the mosaic's rounding."""
    root, frames, _ = drive
    raws = [(T0 + k / 30, _bayer_image(_mosaic(f, "grbg"), T0 + k / 30, "grbg")) for k, f in enumerate(frames)]
    greys = [(T0 + k / 30, _image(f, T0 + k / 30)) for k, f in enumerate(frames)]
    _write_bag(tmp_path / "raw", {"/cam/image_raw": ("sensor_msgs/msg/Image", raws)})
    _write_bag(tmp_path / "grey", {"/cam/image_raw": ("sensor_msgs/msg/Image", greys)})
    status, raw = _track(tmp_path, "raw_out", tmp_path / "raw")
    assert status == 0
    status, grey = _track(tmp_path, "grey_out", tmp_path / "grey")
    assert status == 0
    ok = (raw["valid"] > 0) & (grey["valid"] > 0)
    assert ok.sum() >= 10
    np.testing.assert_allclose(raw["u"][ok], grey["u"][ok], rtol=0.01)
    assert np.array_equal(raw["valid"], grey["valid"])


def test_a_sqlite_bag_file_of_compressed_images(drive, tmp_path, capsys):
    frames = drive[1][:12]
    bag = tmp_path / "sq"
    _write_bag(bag, {"/cam/compressed": ("sensor_msgs/msg/CompressedImage",
                                         [(T0 + k / 30, _compressed(f, T0 + k / 30)) for k, f in enumerate(frames)])},
               storage=StoragePlugin.SQLITE3)
    db3 = next(bag.glob("*.db3"))
    status, vel = _track(tmp_path, "out", db3)
    assert status == 0 and len(vel) == 12 and vel["valid"].sum() >= 10
    assert "ROS 2 bag" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["png", "jpeg"])
def test_compressed_images_with_no_format_are_read_by_their_bytes(drive, tmp_path, capsys, kind):
    """Some drivers leave CompressedImage.format empty: a PNG's or a JPEG's first bytes say what it is, and the
    bag tracks as the same frames with the format given; a depth image's compressedDepth is refused by name."""
    import cv2

    frames = drive[1][:12]

    def message(f, t, fmt):
        ok, buf = cv2.imencode(".png" if kind == "png" else ".jpg", f)
        return TS.types["sensor_msgs/msg/CompressedImage"](header=_header(t), format=fmt, data=buf.reshape(-1))

    for name, fmt in (("blank", ""), ("named", kind)):
        _write_bag(tmp_path / name, {"/cam/compressed": ("sensor_msgs/msg/CompressedImage",
                                                         [(T0 + k / 30, message(f, T0 + k / 30, fmt))
                                                          for k, f in enumerate(frames)])})
    status, blank = _track(tmp_path, "blank_out", tmp_path / "blank")
    assert status == 0
    status, named = _track(tmp_path, "named_out", tmp_path / "named")
    assert status == 0 and blank["valid"].sum() >= 10
    np.testing.assert_array_equal(blank["u"], named["u"])
    capsys.readouterr()
    _write_bag(tmp_path / "depth", {"/cam/compressed": ("sensor_msgs/msg/CompressedImage",
                                                        [(T0, message(frames[0], T0, "16UC1; compressedDepth png"))])})
    status, _ = _track(tmp_path, "depth_out", tmp_path / "depth")
    err = capsys.readouterr().err
    assert status == 2 and "compresseddepth" in err and "is not supported" in err and "Traceback" not in err


def test_zero_stamps_fall_back_to_the_receive_time(drive, tmp_path, capsys):
    frames = drive[1][:12]
    items = []
    for k, f in enumerate(frames):
        msg = _image(f, 0.0)
        items.append((T0 + k / 30, msg))
    bag = tmp_path / "zero"
    _write_bag(bag, {"/cam": ("sensor_msgs/msg/Image", items)})
    status, vel = _track(tmp_path, "out", bag)
    assert status == 0
    assert "12 of 12 images on /cam have a zero header stamp" in capsys.readouterr().err
    np.testing.assert_allclose(vel["t"], T0 + np.arange(12) / 30, atol=2e-6)


def test_a_corrupt_message_is_a_frame_without_an_estimate(drive, tmp_path, capsys):
    frames = drive[1][:12]
    items = [(T0 + k / 30, _image(f, T0 + k / 30)) for k, f in enumerate(frames)]
    items[5] = (items[5][0], bytes(TS.serialize_cdr(items[5][1], "sensor_msgs/msg/Image"))[:200])
    bag = tmp_path / "corrupt"
    _write_bag(bag, {"/cam": ("sensor_msgs/msg/Image", items)})
    status, vel = _track(tmp_path, "out", bag)
    assert status == 1
    assert "cannot read the message" in capsys.readouterr().err
    assert len(vel) == 12 and not vel["valid"][5] and vel["valid"].sum() >= 10


def test_bad_bags_and_topics_are_clear_errors(drive, tmp_path, capsys):
    frames = drive[1][:3]
    images = [(T0 + k / 30, _image(f, T0 + k / 30)) for k, f in enumerate(frames)]
    bag = tmp_path / "two"
    _write_bag(bag, {"/a": ("sensor_msgs/msg/Image", images), "/b": ("sensor_msgs/msg/Image", images),
                     "/imu": ("sensor_msgs/msg/Imu", [(T0, _imu(T0, 0.0))])})
    cases = [
        ((bag,), "2 image topics (/a, /b): name one with --image-topic"),
        ((bag, "--image-topic", "/c"), "the bag has no topic '/c'"),
        ((bag, "--image-topic", "/imu"), "--image-topic '/imu' is a sensor_msgs/msg/Imu"),
        ((bag, "--image-topic", "/a", "--imu-topic", "/a"), "--imu-topic '/a' is a sensor_msgs/msg/Image"),
        ((bag, "--image-topic", "/a", "--imu-topic", "/imu"), "fewer than two readable samples"),
        ((drive[0] / "d" / "frames", "--imu-topic", "/imu"), "--imu-topic is for a ROS 2 bag INPUT"),
        ((drive[0] / "d" / "frames", "--image-topic", "/a"), "--image-topic is for a ROS 2 bag"),
    ]
    for k, (args, message) in enumerate(cases):
        status, _ = _track(tmp_path, f"o{k}", *args)
        err = capsys.readouterr().err
        assert status == 2 and message in err and "Traceback" not in err, (args, err)
    yuv = tmp_path / "yuv"
    odd = _image(frames[0], T0)
    odd.encoding = "32sc4"
    _write_bag(yuv, {"/cam": ("sensor_msgs/msg/Image", [(T0, odd)])})
    status, _ = _track(tmp_path, "oy", yuv)
    err = capsys.readouterr().err
    assert status == 2 and "/cam (sensor_msgs/msg/Image): encoding '32sc4' is not supported" in err
    assert "bayer_rggb8" in err
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"not a bag")
    status, _ = _track(tmp_path, "ob", broken)
    err = capsys.readouterr().err
    assert status == 2 and "cannot open" in err and "as a ROS 2 bag" in err


def test_estimate_reads_a_bag_frame_by_frame(drive, tmp_path, capsys):
    import json

    frames = drive[1][:5]
    bag = tmp_path / "est"
    _write_bag(bag, {"/cam": ("sensor_msgs/msg/Image", [(T0 + k / 30, _image(f, T0 + k / 30))
                                                         for k, f in enumerate(frames)])})
    assert main(["estimate", str(bag), "--vc", "25", "--sequence"]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["file"] for r in records] == [f"{bag}#{k}" for k in range(5)]
    np.testing.assert_allclose([r["t"] for r in records], T0 + np.arange(5) / 30, atol=2e-6)
    assert all(r["valid"] for r in records)
    assert records[0]["u"] == pytest.approx(20.0, rel=0.02)  # the circle's 20 km/h, in the unit of --vc


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_rosbag_out_holds_the_velocity_csv_rows(drive, tmp_path, capsys, storage):
    from rosbags.highlevel import AnyReader

    root, frames, gyro = drive
    images = [(T0 + k / 30, _image(f, T0 + k / 30)) for k, f in enumerate(frames)]
    images[4] = (images[4][0], _image(np.zeros_like(frames[4]), images[4][0]))  # a blank frame: no estimate
    bag = tmp_path / "in"
    _write_bag(bag, {"/cam": ("sensor_msgs/msg/Image", images)})
    out_bag = tmp_path / "out_bag"
    status, vel = _track(tmp_path, "out", bag, "--rosbag-out", out_bag, "--rosbag-storage", storage,
                         "--speed-unit", "km/h")
    assert status == 0
    ok = vel["valid"] > 0
    assert not ok[4] and ok.sum() >= 12
    with AnyReader([out_bag], default_typestore=TS) as r:
        by_topic = {}
        for conn, t_ns, raw in r.messages():
            by_topic.setdefault(conn.topic, []).append((t_ns, r.deserialize(raw, conn.msgtype)))
    twists = by_topic["/mmbvel/twist"]
    assert len(twists) == ok.sum() and len(by_topic["/diagnostics"]) == len(vel) == len(by_topic["/mmbvel/odom"])
    assert len(by_topic["/tf_static"]) == 1
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in twists])
    np.testing.assert_allclose(stamps, vel["t"][ok], atol=2e-6)
    kmh = 1 / 3.6
    for (_, m), u, v, su, sv in zip(twists, vel["u"][ok], vel["v"][ok], vel["sigma_u"][ok], vel["sigma_v"][ok]):
        assert m.header.frame_id == "base_link"
        assert m.twist.twist.linear.x == pytest.approx(u * kmh, rel=1e-6, abs=1e-9)
        assert m.twist.twist.linear.y == pytest.approx(v * kmh, rel=1e-6, abs=1e-6)
        cov = np.asarray(m.twist.covariance).reshape(6, 6)
        assert cov[0, 0] == pytest.approx((su * kmh) ** 2, rel=1e-5) and cov[1, 1] == pytest.approx((sv * kmh) ** 2,
                                                                                                   rel=1e-5)
        assert np.all(np.diag(cov) > 0) and np.all(np.isfinite(cov)) and np.allclose(cov, cov.T)
        assert cov[0, 1] ** 2 < cov[0, 0] * cov[1, 1]
    diag = by_topic["/diagnostics"][4][1].status[0]
    assert diag.message != "valid" and diag.values[0].value == "false"
    odom = by_topic["/mmbvel/odom"][-1][1]
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    pcov = np.asarray(odom.pose.covariance).reshape(6, 6)
    assert pcov[0, 0] > by_topic["/mmbvel/odom"][1][1].pose.covariance[0] > 0
    # the odometry's covariance is the track's own pose covariance (velocity.csv's sigma_x, sigma_y, cov_xy, ...)
    assert pcov[0, 0] == pytest.approx(vel["sigma_x"][-1] ** 2, rel=2e-3)
    assert pcov[1, 1] == pytest.approx(vel["sigma_y"][-1] ** 2, rel=2e-3)
    assert pcov[0, 1] == pytest.approx(vel["cov_xy"][-1], rel=2e-3, abs=1e-12)
    assert pcov[5, 5] == pytest.approx(vel["sigma_heading"][-1] ** 2, rel=2e-3)
    # an existing bag is not replaced without --overwrite, and nothing else is written then
    status, _ = _track(tmp_path, "out2", bag, "--rosbag-out", out_bag)
    assert status == 2 and "--overwrite" in capsys.readouterr().err
    assert not (tmp_path / "out2" / "velocity.csv").exists()


def test_simulate_drive_writes_a_bag_that_tracks(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "0.3", "--size", "128x96",
                 "--half-stroke", "20", "--out", str(out), "--rosbag", str(out / "bag")]) == 0
    assert "9 images on /mmbvel/image_raw" in capsys.readouterr().out
    status, vel = _track(tmp_path, "t", out / "bag", "--imu-topic", "/imu")
    assert status == 0 and len(vel) == 9 and vel["valid"].all()
    np.testing.assert_allclose(vel["t"], 1_700_000_000.0 + np.arange(9) / 30, atol=2e-6)
    assert np.mean(vel["u"]) == pytest.approx(5.556 * 3.6 / 3.6, rel=0.02)


def test_without_rosbags_the_error_names_the_extra(drive, tmp_path, monkeypatch, capsys):
    import sys

    bag = tmp_path / "b"
    _write_bag(bag, {"/cam": ("sensor_msgs/msg/Image", [(T0, _image(drive[1][0], T0))])})
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags now fails
    status, _ = _track(tmp_path, "t", bag)
    assert status == 2 and "pip install 'mmbvel[ros]'" in capsys.readouterr().err


@pytest.mark.parametrize("frame_id", ["base_link", "b", "a_longer_vehicle_frame"])
def test_the_writers_fast_serializer_is_rosbags_own(tmp_path, frame_id):
    from mmbvel.io import RosbagWriter

    w = RosbagWriter(tmp_path / "bag", frame_id=frame_id, odom_frame_id="odom" + frame_id[:3])
    rng = np.random.default_rng(5)
    for key, n in (("twist", 42), ("odom", 85)):
        fast = w._fast[key]
        assert fast._exact  # the packed bytes matched rosbags' at construction
        for t in (0.0, 1_700_000_000.123456789, 3.999999999):
            values = list(rng.normal(size=n))
            msg = fast._build(t, values)
            assert fast.encode(t, values) == bytes(TS.serialize_cdr(msg, fast._msgtype))
    w.close()


def test_the_diagnostics_bytes_are_rosbags_own(tmp_path):
    from types import SimpleNamespace

    from mmbvel.io import RosbagWriter

    w = RosbagWriter(tmp_path / "bag", sensor_frame_id="cam")
    rows = [SimpleNamespace(valid=True, status="filtered", quality=0.8125, reason=None),
            SimpleNamespace(valid=False, status="no_estimate", quality=None, reason="ambiguous ridges: 97%"),
            SimpleNamespace(valid=False, status="rejected", quality=0.31, reason="an outlier (é)"),
            SimpleNamespace(valid=True, status="filtered", quality=1.0, reason=None)]
    for t, row in zip((0.0, 12.5, 1_700_000_000.987654321, 4.0), rows):
        expect = TS.serialize_cdr(w._diagnostic(t, row, row.reason), "diagnostic_msgs/msg/DiagnosticArray")
        assert w._diagnostic_cdr(t, row) == bytes(expect)
    w.close()


@pytest.mark.parametrize("encoding, channels", [("rgb16", 3), ("bgra16", 4), ("8uc3", 3), ("8uc4", 4)])
def test_16_bit_and_opencv_ordered_colour_read_as_grey(drive, encoding, channels):
    """A grey scene in colour: every channel the grey level (16-bit: times 257, big-endian here), read back."""
    frame = drive[1][0]
    h, w = frame.shape
    wide = encoding.endswith("16")
    px = np.repeat((frame.astype(np.uint16) * 257 if wide else frame)[:, :, None], channels, axis=2)
    data = px.astype(">u2").view(np.uint8) if wide else px
    msg = TS.types["sensor_msgs/msg/Image"](header=_header(T0), height=h, width=w, encoding=encoding,
                                            is_bigendian=1 if wide else 0, step=w * channels * (2 if wide else 1),
                                            data=np.ascontiguousarray(data).reshape(-1))
    got = decode_image(msg, "sensor_msgs/msg/Image")
    want = frame.astype(np.uint16) * 257 if wide else frame
    assert got.dtype == want.dtype and np.max(np.abs(got.astype(int) - want)) <= (257 if wide else 1)


def test_a_row_too_short_for_its_encoding_is_a_clear_error(drive):
    frame = drive[1][0]
    h, w = frame.shape
    msg = TS.types["sensor_msgs/msg/Image"](header=_header(T0), height=h, width=w, encoding="rgb8", is_bigendian=0,
                                            step=w, data=np.repeat(frame, 3).reshape(-1))
    with pytest.raises(ValueError, match="too short for .* pixels of rgb8"):
        decode_image(msg, "sensor_msgs/msg/Image")
