"""CAN out: mmbvel's DBC and `track --can-log`, read back with python-can and decoded with cantools."""

import numpy as np
import pytest

cantools = pytest.importorskip("cantools")
can = pytest.importorskip("can")

from mmbvel.cli.main import main  # noqa: E402
from mmbvel.io import read_velocity  # noqa: E402


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    root = tmp_path_factory.mktemp("candrive")
    assert main(["simulate-drive", "--scenario", "circle1", "--duration", "0.5", "--size", "128x96",
                 "--half-stroke", "20", "--out", str(root / "d")]) == 0
    # one blank frame: a frame without an estimate is sent with its validity bits cleared
    from mmbvel.io import write_frame

    write_frame(root / "d" / "frames" / "frame_000004.png", np.zeros((96, 128), np.uint8))
    return root


def test_the_dbc_loads_and_takes_the_sensor_files_ids(tmp_path, capsys):
    assert main(["dbc", "-o", str(tmp_path / "a.dbc")]) == 0
    db = cantools.database.load_file(str(tmp_path / "a.dbc"))
    assert {m.name: m.frame_id for m in db.messages} == {"MMBVEL_Velocity": 0x6C0, "MMBVEL_Status": 0x6C1,
                                                         "MMBVEL_Time": 0x6C2}
    vel = db.get_message_by_name("MMBVEL_Velocity")
    assert vel.get_signal_by_name("VelX").scale <= 0.01 and vel.get_signal_by_name("VelY").scale <= 0.01
    config = tmp_path / "s.toml"
    config.write_text("[outputs]\ncan_velocity_id = 0x18FF0100\ncan_status_id = 0x18FF0110\ncan_extended_id = true\n")
    assert main(["dbc", "-o", str(tmp_path / "b.dbc"), "--config", str(config)]) == 0
    db = cantools.database.load_file(str(tmp_path / "b.dbc"))
    assert all(m.is_extended_frame for m in db.messages)
    assert db.get_message_by_name("MMBVEL_Time").frame_id == 0x18FF0111
    assert main(["dbc", "-o", str(tmp_path / "a.dbc")]) == 2
    assert "--overwrite" in capsys.readouterr().err


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_the_can_log_decodes_to_the_velocity_csv(drive, tmp_path, suffix, capsys):
    log = tmp_path / f"out{suffix}"
    assert main(["track", str(drive / "d" / "frames"), "--config", str(drive / "d" / "sensor.toml"), "--gyro",
                 str(drive / "d" / "gyro.csv"), "-o", str(tmp_path / "t"), "--can-log", str(log)]) == 0
    assert main(["dbc", "-o", str(tmp_path / "m.dbc")]) == 0
    capsys.readouterr()
    db = cantools.database.load_file(str(tmp_path / "m.dbc"))
    vel = read_velocity(tmp_path / "t" / "velocity.csv")
    decoded = {"MMBVEL_Velocity": [], "MMBVEL_Status": [], "MMBVEL_Time": []}
    for msg in can.LogReader(str(log)):
        m = db.get_message_by_frame_id(msg.arbitration_id)
        decoded[m.name].append(m.decode(msg.data, decode_choices=False))
    n = len(vel)
    assert all(len(v) == n for v in decoded.values())  # one set per frame, invalid ones too
    ok = vel["valid"] > 0
    assert not ok[4] and ok.sum() >= 12
    vx = np.array([d["VelX"] for d in decoded["MMBVEL_Velocity"]])
    vy = np.array([d["VelY"] for d in decoded["MMBVEL_Velocity"]])
    valid = np.array([d["ValidX"] for d in decoded["MMBVEL_Velocity"]])
    np.testing.assert_array_equal(valid, ok.astype(int))
    np.testing.assert_allclose(vx[ok], vel["u"][ok], atol=0.005 + 1e-9)  # the DBC's resolution, 0.01 m/s
    np.testing.assert_allclose(vy[ok], vel["v"][ok], atol=0.0005 + 1e-9)
    assert vx[4] == 0 and vy[4] == 0
    slip = np.array([d["SlipAngle"] for d in decoded["MMBVEL_Velocity"]])
    np.testing.assert_allclose(slip[ok], vel["slip_deg"][ok], atol=0.006)
    dist = np.array([d["Distance"] for d in decoded["MMBVEL_Status"]])
    np.testing.assert_allclose(dist, vel["distance_m"], atol=0.006)
    stamp = np.array([d["Timestamp"] for d in decoded["MMBVEL_Time"]]) * 1e-6
    np.testing.assert_allclose(stamp, vel["t"], atol=2e-6)
    counters = [d["Counter"] for d in decoded["MMBVEL_Velocity"]]
    assert counters == [k % 16 for k in range(n)]
    status = decoded["MMBVEL_Status"][4]["Status"]
    assert status in (1, 2)  # no estimate (or rejected)


def test_a_bad_can_log_is_refused_before_anything_is_written(drive, tmp_path, capsys):
    assert main(["track", str(drive / "d" / "frames"), "--vc", "6.944", "-o", str(tmp_path / "t"),
                 "--can-log", str(tmp_path / "x.can")]) == 2
    assert "a CAN log is .asc, .blf" in capsys.readouterr().err
    assert not (tmp_path / "t" / "velocity.csv").exists()


def test_live_messages_on_a_virtual_bus(drive, tmp_path, capsys):
    import threading

    received = []
    bus = can.Bus(channel="mmbvel-test", interface="virtual", receive_own_messages=False)
    done = threading.Event()

    def listen():
        while not done.is_set():
            msg = bus.recv(timeout=0.05)
            if msg is not None:
                received.append(msg)

    th = threading.Thread(target=listen)
    th.start()
    try:
        assert main(["track", str(drive / "d" / "frames"), "--vc", "6.944", "-o", str(tmp_path / "t"),
                     "--can", "mmbvel-test", "--can-interface", "virtual"]) == 0
    finally:
        import time

        time.sleep(0.3)
        done.set()
        th.join()
        bus.shutdown()
    capsys.readouterr()
    n = len(read_velocity(tmp_path / "t" / "velocity.csv"))
    assert len(received) == 3 * n
    assert {m.arbitration_id for m in received} == {0x6C0, 0x6C1, 0x6C2}
    # a bus that cannot be opened is an error before tracking starts
    assert main(["track", str(drive / "d" / "frames"), "--vc", "6.944", "-o", str(tmp_path / "t2"),
                 "--can", "can9", "--can-interface", "nosuchinterface"]) == 2
    assert "cannot open the CAN bus 'can9'" in capsys.readouterr().err
    assert not (tmp_path / "t2" / "velocity.csv").exists()


def test_the_encoders_packing_is_cantools_own():
    from types import SimpleNamespace

    from mmbvel.io import CanEncoder

    enc = CanEncoder(velocity_id=0x123, status_id=0x124)
    rng = np.random.default_rng(11)
    for k in range(300):
        valid = k % 7 != 3
        row = SimpleNamespace(valid=valid, u=float(rng.uniform(-400, 400)), v=float(rng.uniform(-40, 40)),
                              sigma_u=float(rng.uniform(0, 1)), sigma_v=float(rng.uniform(0, 1)),
                              quality=None if k % 11 == 0 else float(rng.uniform(-0.1, 1.1)),
                              status=("updated", "invalid", "stationary", "rejected")[k % 4],
                              distance=float(rng.uniform(0, 2e5)))
        t = float(rng.uniform(0, 1e4))
        for name, vals in enc.signal_values(t, row, mps=0.5).items():
            msg = enc.db.get_message_by_name(name)
            assert enc._packers[name].pack(vals) == msg.encode(vals, strict=True)  # in range, packed alike
    vel = enc.db.get_message_by_name("MMBVEL_Velocity")
    vals = {"VelX": -1.235, "VelY": 0.0305, "SlipAngle": 12.345, "Quality": 200, "ValidX": 1, "ValidY": 0,
            "ValidSlip": 1, "Standstill": 0, "Counter": 9}
    assert enc._packers["MMBVEL_Velocity"].pack(vals) == vel.encode(vals, strict=False)
