"""CAN out: mmbvel's own DBC, and the messages of each tracked frame encoded with it (cantools, python-can).

Three messages a frame, on ids from the sensor file (``outputs.can_velocity_id``
for the velocity, ``outputs.can_status_id`` and the id after it for the
status and the time), by default 0x6C0-0x6C2, clear of the ranges that
OxTS (0x600-0x62F), Racelogic VBOX (0x301-0x30A) and Kistler Correvit
devices use by default:

``MMBVEL_Velocity``  VelX, VelY (m/s, the body frame, x forward, y left),
                     SlipAngle (deg), Quality (0-255), a validity bit for
                     each, Standstill, a rolling Counter (0-15).
``MMBVEL_Status``    Speed |V| (m/s), SigmaX, SigmaY (m/s), Status (an
                     enumeration of the frame's state), Counter, Distance (m).
``MMBVEL_Time``      Timestamp (us since the first frame), Counter.

A frame without a valid velocity is sent with its validity bits cleared
(and its values 0), never dropped. ``cantools`` and ``python-can`` are the
``[can]`` extra.
"""

from __future__ import annotations

import math

__all__ = ["CAN_LOG_SUFFIXES", "CAN_STATUS", "CanBusWriter", "CanEncoder", "CanLogWriter", "dbc_text"]

#: the CAN log files python-can's loggers write, by their suffix
CAN_LOG_SUFFIXES = (".asc", ".blf", ".log", ".csv", ".trc")

#: the Status signal's values
CAN_STATUS = {"valid": 0, "no_estimate": 1, "rejected": 2, "unreadable": 3, "reset": 4, "stationary": 5}
_STATUS_OF_ROW = {"initialised": "valid", "updated": "valid", "raw": "valid", "invalid": "no_estimate",
                  "rejected": "rejected", "unreadable": "unreadable", "reset": "reset", "stationary": "stationary"}


def _id(can_id: int, extended: bool) -> int:
    # a DBC marks an extended id by its top bit
    return can_id | 0x80000000 if extended else can_id


def dbc_text(*, velocity_id: int = 0x6C0, status_id: int = 0x6C1, extended: bool = False) -> str:
    """mmbvel's DBC: the three messages (see the module notes) on the ids given.

    Examples
    --------
    >>> import cantools
    >>> db = cantools.database.load_string(dbc_text())
    >>> sorted(m.name for m in db.messages)
    ['MMBVEL_Status', 'MMBVEL_Time', 'MMBVEL_Velocity']
    """
    v, s, t = (_id(i, extended) for i in (velocity_id, status_id, status_id + 1))
    enum = " ".join(f'{n} "{k}"' for k, n in CAN_STATUS.items())
    return f'''VERSION "mmbvel 1"

NS_ :

BS_:

BU_: MMBVEL

BO_ {v} MMBVEL_Velocity: 8 MMBVEL
 SG_ VelX : 0|16@1- (0.01,0) [-327.68|327.67] "m/s" Vector__XXX
 SG_ VelY : 16|16@1- (0.001,0) [-32.768|32.767] "m/s" Vector__XXX
 SG_ SlipAngle : 32|16@1- (0.01,0) [-327.68|327.67] "deg" Vector__XXX
 SG_ Quality : 48|8@1+ (1,0) [0|255] "" Vector__XXX
 SG_ ValidX : 56|1@1+ (1,0) [0|1] "" Vector__XXX
 SG_ ValidY : 57|1@1+ (1,0) [0|1] "" Vector__XXX
 SG_ ValidSlip : 58|1@1+ (1,0) [0|1] "" Vector__XXX
 SG_ Standstill : 59|1@1+ (1,0) [0|1] "" Vector__XXX
 SG_ Counter : 60|4@1+ (1,0) [0|15] "" Vector__XXX

BO_ {s} MMBVEL_Status: 8 MMBVEL
 SG_ Speed : 0|16@1+ (0.01,0) [0|655.35] "m/s" Vector__XXX
 SG_ SigmaX : 16|8@1+ (0.002,0) [0|0.51] "m/s" Vector__XXX
 SG_ SigmaY : 24|8@1+ (0.002,0) [0|0.51] "m/s" Vector__XXX
 SG_ Status : 32|4@1+ (1,0) [0|15] "" Vector__XXX
 SG_ Counter : 36|4@1+ (1,0) [0|15] "" Vector__XXX
 SG_ Distance : 40|24@1+ (0.01,0) [0|167772.15] "m" Vector__XXX

BO_ {t} MMBVEL_Time: 8 MMBVEL
 SG_ Timestamp : 0|48@1+ (1,0) [0|281474976710655] "us" Vector__XXX
 SG_ Counter : 48|4@1+ (1,0) [0|15] "" Vector__XXX

CM_ BO_ {v} "mmbvel: the vehicle's velocity from one modulated-motion-blur frame, body frame x forward y left";
CM_ SG_ {v} VelX "forward velocity; 0 and ValidX = 0 when the frame has none";
CM_ SG_ {v} VelY "leftward velocity; 0 and ValidY = 0 when the frame has none";
CM_ SG_ {v} SlipAngle "side-slip angle atan2(VelY, VelX)";
CM_ SG_ {v} Quality "the frame's estimate's quality, 0-1 scaled to 0-255";
CM_ SG_ {s} SigmaX "one-sigma uncertainty of VelX (saturates at 0.51)";
CM_ SG_ {s} Distance "distance dead-reckoned since the start";
CM_ SG_ {t} Timestamp "the frame's time in microseconds since the first frame";
VAL_ {s} Status {enum} ;
'''


class CanEncoder:
    """Each tracked row as the DBC's three messages: ``(arbitration_id, data, is_extended)`` tuples.

    Parameters
    ----------
    velocity_id, status_id : int
        The ids (the time message takes ``status_id + 1``).
    extended : bool
        29-bit ids.
    """

    def __init__(self, *, velocity_id: int = 0x6C0, status_id: int = 0x6C1, extended: bool = False):
        try:
            import cantools
        except ImportError:
            raise ImportError("CAN output needs cantools and python-can: pip install 'mmbvel[can]'") from None
        self.db = cantools.database.load_string(dbc_text(velocity_id=velocity_id, status_id=status_id,
                                                         extended=extended))
        self.extended = extended
        self._msgs = {m.name: m for m in self.db.messages}
        self._packers = {m.name: _IntelPacker(m) for m in self.db.messages}
        self.counter = 0

    def encode(self, t: float, row, *, mps: float = 1.0):
        """The three messages of one row (u, v, sigmas in the run's unit; ``mps`` metres per second of it)."""
        return [(self._msgs[name].frame_id, self._packers[name].pack(vals), self.extended)
                for name, vals in self.signal_values(t, row, mps=mps).items()]

    def signal_values(self, t: float, row, *, mps: float = 1.0) -> dict:
        """The signals' values of one row, message by message (each within its signal's range); advances the counter."""
        ok = bool(row.valid)
        u = row.u * mps if ok else 0.0
        v = row.v * mps if ok else 0.0
        su = min(row.sigma_u * mps, 0.51) if ok else 0.51
        sv = min(row.sigma_v * mps, 0.51) if ok else 0.51
        slip = math.degrees(math.atan2(v, u)) if ok else 0.0
        q = row.quality
        status = CAN_STATUS[_STATUS_OF_ROW.get(row.status, "no_estimate")]
        c = self.counter
        self.counter = (self.counter + 1) % 16
        values = {
            "MMBVEL_Velocity": {"VelX": _clip(u, 327.67), "VelY": _clip(v, 32.767), "SlipAngle": _clip(slip, 327.67),
                                "Quality": 0 if q is None else int(round(255 * min(max(q, 0.0), 1.0))),
                                "ValidX": int(ok), "ValidY": int(ok), "ValidSlip": int(ok and abs(u) > 0.1),
                                "Standstill": int(row.status == "stationary"), "Counter": c},
            "MMBVEL_Status": {"Speed": min(math.hypot(u, v), 655.35), "SigmaX": su, "SigmaY": sv, "Status": status,
                              "Counter": c, "Distance": min(row.distance, 167772.15)},
            "MMBVEL_Time": {"Timestamp": max(0, int(round(t * 1e6))), "Counter": c},
        }
        return values


class _IntelPacker:
    """A message's signals packed as cantools packs them, for a message of little-endian integer signals.

    Each value is scaled (raw = round((value - offset) / scale)), kept to its
    bits (two's complement when signed) and shifted to its start bit. A
    message with other kinds of signals is left to cantools (``Message.encode``).
    Every value is clipped to its signal's range by the caller, so no range
    check is made.
    """

    def __init__(self, message):
        self._message = message
        self._length = message.length
        simple = all(sig.byte_order == "little_endian" and not sig.is_float for sig in message.signals)
        self._signals = [(sig.name, float(sig.scale), float(sig.offset), sig.start, (1 << sig.length) - 1)
                         for sig in message.signals] if simple else None

    def pack(self, values: dict) -> bytes:
        """The message's data bytes of ``values`` (every signal's value by name)."""
        if self._signals is None:
            return self._message.encode(values, strict=False)
        word = 0
        for name, scale, offset, start, mask in self._signals:
            raw = values[name]
            if scale != 1.0 or offset != 0.0:
                raw = (raw - offset) / scale
            word |= (int(round(raw)) & mask) << start
        return word.to_bytes(self._length, "little")


def _clip(x: float, limit: float) -> float:
    return min(max(x, -limit), limit)


class CanLogWriter:
    """A CAN log file (.asc, .blf, .log, ... by its suffix, python-can's loggers) of the encoded rows.

    Raises
    ------
    FileExistsError
        When ``path`` exists and ``overwrite`` is False.
    ValueError
        For a suffix python-can has no logger for.
    """

    def __init__(self, path, encoder: CanEncoder, *, overwrite: bool = False):
        from pathlib import Path

        try:
            import can
        except ImportError:
            raise ImportError("CAN output needs cantools and python-can: pip install 'mmbvel[can]'") from None
        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists; pass --overwrite to replace it")
        if path.suffix.lower() not in CAN_LOG_SUFFIXES:
            raise ValueError(f"{path}: a CAN log is {', '.join(CAN_LOG_SUFFIXES)}, by its suffix")
        self._can = can
        self._logger = can.Logger(str(path))
        self.encoder = encoder
        self.path = path

    def write(self, t: float, row, *, mps: float = 1.0) -> None:
        """One row's three messages, stamped ``t``."""
        for arb, data, ext in self.encoder.encode(t, row, mps=mps):
            self._logger(self._can.Message(timestamp=t, arbitration_id=arb & 0x1FFFFFFF, data=data,
                                           is_extended_id=ext))

    def close(self) -> None:
        if self._logger is not None:
            self._logger.stop()
            self._logger = None


class CanBusWriter(CanLogWriter):
    """The encoded rows sent live on a CAN bus (python-can's ``can.Bus``: socketcan, virtual, pcan, ...).

    Raises
    ------
    OSError
        When the bus cannot be opened (the message names the channel and
        interface).
    """

    def __init__(self, channel: str, encoder: CanEncoder, *, interface: str = "socketcan",
                 bitrate: int | None = None):
        try:
            import can
        except ImportError:
            raise ImportError("CAN output needs cantools and python-can: pip install 'mmbvel[can]'") from None
        kw = {"bitrate": bitrate} if bitrate else {}
        try:
            self._bus = can.Bus(channel=channel, interface=interface, **kw)
        except Exception as exc:  # python-can raises per-interface errors
            raise OSError(f"cannot open the CAN bus {channel!r} on interface {interface!r}: {exc}") from None
        self._can = can
        self.encoder = encoder
        self.path = None
        self._logger = self._bus.send

    def close(self) -> None:
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
            self._logger = None
