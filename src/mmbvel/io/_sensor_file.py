"""The sensor file: one TOML file that says what a built MMB sensor is, how it is mounted, and how it was calibrated.

A sensor as built is never quite its drawing: the stroke runs a few per cent
off its nominal speed, the camera sits turned on its bracket, the cam rounds
its turns. The file keeps the design (``[sensor]``, ``[mount]``) apart from
what a calibration drive measured (``[calibration]``); the values a command
runs with are the design's corrected by the calibration:

- vc = ``sensor.vc`` x ``calibration.vc_scale``;
- the mount's rotation = ``mount.rotation_deg`` + ``calibration.rotation_deg``;
- the cam's turn share = ``calibration.turn_share``, else ``sensor.turn_share``.

The file is read with the standard library's :mod:`tomllib`; every key is
checked (type, range, and settings that exclude each other), and an error
names the key and, where it can be found, its line.

Format::

    [sensor]
    vc = 6.944              # nominal modulation (stroke) speed, > 0, in speed_unit
    speed_unit = "m/s"      # "m/s", "km/h" or "mph": the unit of vc and of u, v
    stroke = "triangle"     # "triangle", "cam" (phase not locked) or "locked-cam"
    turn_share = 0.12       # a cam's turn share, [0, 0.45) (optional)
    exposure = 0.0115       # exposure time, s (optional)
    fps = 30.0              # frame rate of a folder of frames (optional)

    [mount]
    rotation_deg = 0.0      # image axes from the default mount, deg CCW from above
    mirror = false          # the image y axis is flipped
    camera_offset_m = [0.0, 0.0]   # camera from the vehicle's reference point, m (forward, left)

    [calibration.vc_scale]  # likewise rotation_deg, turn_share, clock_offset_s
    value = 1.0412
    sigma = 0.0004
    drive = "drives/cal"
    date = 2026-12-21

    [outputs]
    frame_id = "base_link"
    odom_frame_id = "odom"
    can_velocity_id = 0x6C0
    can_status_id = 0x6C1
    can_extended_id = false
"""

from __future__ import annotations

import datetime
import math
import os
import re
import tempfile
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

__all__ = [
    "STROKE_KINDS",
    "Calibrated",
    "Calibration",
    "Outputs",
    "SensorFile",
    "SensorFileError",
    "format_sensor_file",
    "parse_sensor_toml",
    "read_sensor_file",
    "sensor_template",
    "with_calibration",
    "write_sensor_file",
    "write_text_atomic",
]

#: the stroke models a sensor file names: the ideal triangle, a cam whose phase drifts against the exposure,
#: and a cam locked to the exposure
STROKE_KINDS = ("triangle", "cam", "locked-cam")
_SPEED_UNITS = ("m/s", "km/h", "mph")
_CALIBRATED = ("vc_scale", "rotation_deg", "turn_share", "clock_offset_s")


class SensorFileError(ValueError):
    """A sensor file that cannot be read or holds a wrong setting; the message names the file, the line and the key.

    Attributes
    ----------
    key : str or None
        The setting at fault (``"sensor.vc"``, ``"calibration.turn_share.value"``), when there is one.
    detail : str
        The message without the file and line.
    """

    def __init__(self, message: str, *, key: str | None = None, detail: str | None = None):
        super().__init__(message)
        self.key = key
        self.detail = detail if detail is not None else message


@dataclass(frozen=True)
class Calibrated:
    """One calibrated value with its standard error and where it came from.

    Attributes
    ----------
    value, sigma : float
        The value and its one-sigma standard error (>= 0).
    drive : str or None
        The calibration drive it was measured on.
    date : str or None
        The day it was measured (ISO 8601, ``YYYY-MM-DD``).
    """

    value: float
    sigma: float
    drive: str | None = None
    date: str | None = None


@dataclass(frozen=True)
class Calibration:
    """What a calibration drive measured; None where it measured nothing.

    Attributes
    ----------
    vc_scale : Calibrated or None
        The true vc over the nominal ``sensor.vc``.
    rotation_deg : Calibrated or None
        The mount's rotation on top of ``mount.rotation_deg``, degrees CCW.
    turn_share : Calibrated or None
        The cam's turn share (in place of ``sensor.turn_share``).
    clock_offset_s : Calibrated or None
        The reference's clock minus the frames' clock, s (a record of the
        calibration; tracking does not use it).
    """

    vc_scale: Calibrated | None = None
    rotation_deg: Calibrated | None = None
    turn_share: Calibrated | None = None
    clock_offset_s: Calibrated | None = None


@dataclass(frozen=True)
class Outputs:
    """Names and ids the outputs to other stacks use.

    Attributes
    ----------
    frame_id : str
        The ROS frame of the velocity (the vehicle's, once the mount is
        applied), ``"base_link"``.
    odom_frame_id : str
        The ROS frame of the dead-reckoned pose, ``"odom"``.
    can_velocity_id, can_status_id : int
        CAN arbitration ids of the velocity and the status messages (the
        time message takes the id after the status's).
    can_extended_id : bool
        29-bit (extended) CAN ids instead of 11-bit ones.
    """

    frame_id: str = "base_link"
    odom_frame_id: str = "odom"
    can_velocity_id: int = 0x6C0
    can_status_id: int = 0x6C1
    can_extended_id: bool = False


@dataclass(frozen=True)
class SensorFile:
    """A sensor file's settings (see the module notes); the ``effective_*`` properties are what a command runs with.

    Attributes
    ----------
    vc : float or None
        Nominal modulation speed, in ``speed_unit`` (None: not in the file).
    speed_unit : str
        ``"m/s"``, ``"km/h"`` or ``"mph"``.
    stroke : str
        One of :data:`STROKE_KINDS`.
    turn_share : float or None
        The design's turn share of a cam.
    exposure, fps : float or None
        Exposure time (s) and frame rate (1/s), when known.
    rotation_deg : float
        The mount's rotation from the default mount, degrees CCW seen from
        above (``mmbvel track --mount-rotation``).
    mirror : bool
        The image y axis is flipped.
    camera_offset : (float, float)
        The camera's position from the vehicle's reference point, m
        (forward, left).
    calibration : Calibration
    outputs : Outputs
    path : str or None
        The file it was read from.
    """

    vc: float | None = None
    speed_unit: str = "m/s"
    stroke: str = "triangle"
    turn_share: float | None = None
    exposure: float | None = None
    fps: float | None = None
    rotation_deg: float = 0.0
    mirror: bool = False
    camera_offset: tuple[float, float] = (0.0, 0.0)
    calibration: Calibration = field(default_factory=Calibration)
    outputs: Outputs = field(default_factory=Outputs)
    path: str | None = None

    def __post_init__(self):
        _check_settings(self)

    @property
    def effective_vc(self) -> float | None:
        """vc corrected by the calibration's scale (None without a vc)."""
        if self.vc is None:
            return None
        scale = self.calibration.vc_scale
        return self.vc * (scale.value if scale is not None else 1.0)

    @property
    def effective_rotation_deg(self) -> float:
        """The mount's rotation with the calibration's on top, degrees."""
        cal = self.calibration.rotation_deg
        return self.rotation_deg + (cal.value if cal is not None else 0.0)

    @property
    def effective_turn_share(self) -> float | None:
        """The calibration's turn share, else the design's (None: none known)."""
        cal = self.calibration.turn_share
        return cal.value if cal is not None else self.turn_share

    def stroke_options(self) -> dict:
        """The estimator's ``{"stroke": ..., "turn_share": ...}`` for this sensor (``mmbvel track --stroke``'s spelling).

        A triangle is ``"triangle"``; a cam ``"cam"`` with its share (None:
        fitted frame by frame); a locked cam its share as a number.
        """
        share = self.effective_turn_share
        if self.stroke == "triangle":
            return {"stroke": "triangle", "turn_share": None}
        if self.stroke == "cam":
            return {"stroke": "cam", "turn_share": share}
        return {"stroke": float(share), "turn_share": None}


def _path_prefix(path) -> str:
    return f"{path}: " if path else ""


def _check_settings(s: SensorFile) -> None:
    """Ranges and the settings that exclude each other; a SensorFileError naming the key."""
    def fail(key: str, msg: str):
        raise SensorFileError(f"{_path_prefix(s.path)}{key}: {msg}", key=key, detail=f"{key}: {msg}")

    if s.vc is not None and not (math.isfinite(s.vc) and s.vc > 0):
        fail("sensor.vc", f"must be a positive number, got {s.vc!r}")
    if s.speed_unit not in _SPEED_UNITS:
        fail("sensor.speed_unit", f"must be one of {', '.join(map(repr, _SPEED_UNITS))}, got {s.speed_unit!r}")
    if s.stroke not in STROKE_KINDS:
        fail("sensor.stroke", f"must be one of {', '.join(map(repr, STROKE_KINDS))}, got {s.stroke!r}")
    for key, x in (("sensor.exposure", s.exposure), ("sensor.fps", s.fps)):
        if x is not None and not (math.isfinite(x) and x > 0):
            fail(key, f"must be a positive number, got {x!r}")
    for key, share in (("sensor.turn_share", s.turn_share),
                       ("calibration.turn_share.value", s.effective_turn_share)):
        if share is not None and not 0.0 <= share < 0.45:
            fail(key, f"a cam's turn share must be in [0, 0.45), got {share!r}")
    if s.stroke == "triangle" and s.effective_turn_share is not None:
        key = "calibration.turn_share" if s.calibration.turn_share is not None else "sensor.turn_share"
        fail(key, 'a triangle stroke has no turn share: set sensor.stroke = "cam" or "locked-cam", or remove it')
    if s.stroke == "locked-cam" and s.effective_turn_share is None:
        fail("sensor.turn_share", 'a "locked-cam" stroke needs its turn share (sensor.turn_share, or a calibration\'s)')
    if not math.isfinite(s.rotation_deg):
        fail("mount.rotation_deg", f"must be a finite number of degrees, got {s.rotation_deg!r}")
    if len(s.camera_offset) != 2 or not all(math.isfinite(x) for x in s.camera_offset):
        fail("mount.camera_offset_m", f"must be two finite numbers [forward, left] in metres, got {s.camera_offset!r}")
    scale = s.calibration.vc_scale
    if scale is not None and not 0.5 <= scale.value <= 2.0:
        fail("calibration.vc_scale.value", f"must be the true vc over the nominal, 0.5-2, got {scale.value!r}")
    for name in _CALIBRATED:
        c = getattr(s.calibration, name)
        if c is not None and not (math.isfinite(c.value) and math.isfinite(c.sigma) and c.sigma >= 0):
            fail(f"calibration.{name}", f"needs a finite value and a sigma >= 0, got {c.value!r} +- {c.sigma!r}")
    o = s.outputs
    limit = 1 << (29 if o.can_extended_id else 11)
    for key in ("can_velocity_id", "can_status_id"):
        if not 0 <= getattr(o, key) < limit:
            bits = 29 if o.can_extended_id else 11
            fail(f"outputs.{key}", f"must be {'an' if bits == 11 else 'a'} {bits}-bit CAN id, 0 to {limit - 1:#x}, got {getattr(o, key):#x}")
    if o.can_velocity_id in (o.can_status_id, o.can_status_id + 1):
        fail("outputs.can_status_id", f"it and the id after it (the time message's) must differ from "
                                      f"outputs.can_velocity_id ({o.can_velocity_id:#x})")
    if o.can_status_id + 1 >= limit:
        fail("outputs.can_status_id", f"the id after it (the time message's) must be a CAN id too, below {limit:#x}")


# --------------------------------------------------------------------------- reading
class _Reader:
    """Typed access to one table of the parsed TOML, each error naming the key and its line."""

    def __init__(self, text: str, path: str, table: str, data: dict):
        self.text, self.path, self.table, self.data = text, path, table, dict(data)

    def fail(self, key: str, msg: str):
        line = _line_of(self.text, self.table, key)
        where = f"{self.path}:{line}: " if line and self.path else f"{self.path}: " if self.path else ""
        raise SensorFileError(f"{where}{self.table}.{key}: {msg}")

    def take(self, key: str, kind: str, default=None):
        if key not in self.data:
            return default
        x = self.data.pop(key)
        if kind == "number":
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                self.fail(key, f"must be a number, got {_toml_repr(x)}")
            return float(x)
        if kind == "int":
            if isinstance(x, bool) or not isinstance(x, int):
                self.fail(key, f"must be an integer, got {_toml_repr(x)}")
            return x
        if kind == "bool":
            if not isinstance(x, bool):
                self.fail(key, f"must be true or false, got {_toml_repr(x)}")
            return x
        if kind == "date":
            if isinstance(x, datetime.date):
                return x.isoformat()[:10]
            if isinstance(x, str) and re.fullmatch(r"\d{4}-\d{2}-\d{2}", x):
                return x
            self.fail(key, f"must be a date, YYYY-MM-DD, got {_toml_repr(x)}")
        if kind == "pair":
            if not (isinstance(x, list) and len(x) == 2 and all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                                                for c in x)):
                self.fail(key, f"must be two numbers, [forward, left], got {_toml_repr(x)}")
            return (float(x[0]), float(x[1]))
        if not isinstance(x, str):
            self.fail(key, f"must be a string, got {_toml_repr(x)}")
        return x

    def done(self, known) -> None:
        for key in self.data:
            hint = f" (known keys: {', '.join(known)})" if known else ""
            self.fail(key, f"unknown key{hint}")


def _toml_repr(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, dict):
        return "a table"
    if isinstance(x, list):
        return f"an array {x!r}"
    return repr(x)


def _line_of(text: str, table: str, key: str) -> int | None:
    """The line of ``key`` in ``[table]`` (a dotted table for a sub-table), or of the table's header; None if not found."""
    header = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\- \"]+?)\s*\]\s*(#.*)?$")
    current = ""
    header_line = None
    for n, line in enumerate(text.splitlines(), start=1):
        m = header.match(line)
        if m:
            current = m.group(1).replace(" ", "").replace('"', "")
            if current == f"{table}.{key}":
                return n
            if current == table:
                header_line = n
            continue
        if current == table and re.match(rf"^\s*\"?{re.escape(key)}\"?\s*=", line):
            return n
    if table == "" or header_line is None:
        return None
    return header_line


def read_sensor_file(path) -> SensorFile:
    """Read and check a sensor file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    SensorFile

    Raises
    ------
    SensorFileError
        When the file cannot be read, is not TOML (the parser's line and
        column), or holds an unknown key, a wrong type or a value out of
        range (the key and its line).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "sensor.toml"
    >>> _ = p.write_text('[sensor]\\nvc = 25\\nspeed_unit = "km/h"\\n')
    >>> s = read_sensor_file(p)
    >>> s.effective_vc, s.speed_unit, s.stroke
    (25.0, 'km/h', 'triangle')
    """
    path = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SensorFileError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SensorFileError(f"{path}: cannot be read ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SensorFileError(f"{path}: not a valid TOML file: {exc}") from None
    return parse_sensor_toml(data, text=text, path=path)


def parse_sensor_toml(data: dict, *, text: str = "", path: str = "") -> SensorFile:
    """A :class:`SensorFile` from parsed TOML (``tomllib.loads``); ``text`` finds the lines for the errors."""
    top = _Reader(text, path, "", data)
    tables = {}
    for name in ("sensor", "mount", "calibration", "outputs"):
        t = data.get(name, {})
        if not isinstance(t, dict):
            raise SensorFileError(f"{_path_prefix(path)}{name}: must be a table ([{name}]), got {_toml_repr(t)}")
        tables[name] = t
        top.data.pop(name, None)
    for key in top.data:
        line = _line_of(text, "", key) or _header_line(text, key)
        where = f"{path}:{line}: " if line and path else _path_prefix(path)
        raise SensorFileError(f"{where}{key}: unknown table or key (known tables: [sensor], [mount], "
                              "[calibration], [outputs])")
    r = _Reader(text, path, "sensor", tables["sensor"])
    sensor = {"vc": r.take("vc", "number"), "speed_unit": r.take("speed_unit", "str", "m/s"),
              "stroke": r.take("stroke", "str", "triangle"), "turn_share": r.take("turn_share", "number"),
              "exposure": r.take("exposure", "number"), "fps": r.take("fps", "number")}
    r.done(("vc", "speed_unit", "stroke", "turn_share", "exposure", "fps"))
    r = _Reader(text, path, "mount", tables["mount"])
    mount = {"rotation_deg": r.take("rotation_deg", "number", 0.0), "mirror": r.take("mirror", "bool", False),
             "camera_offset": r.take("camera_offset_m", "pair", (0.0, 0.0))}
    r.done(("rotation_deg", "mirror", "camera_offset_m"))
    calibration = _read_calibration(text, path, tables["calibration"])
    r = _Reader(text, path, "outputs", tables["outputs"])
    d = Outputs()
    outputs = Outputs(frame_id=r.take("frame_id", "str", d.frame_id),
                      odom_frame_id=r.take("odom_frame_id", "str", d.odom_frame_id),
                      can_velocity_id=r.take("can_velocity_id", "int", d.can_velocity_id),
                      can_status_id=r.take("can_status_id", "int", d.can_status_id),
                      can_extended_id=r.take("can_extended_id", "bool", d.can_extended_id))
    r.done([f.name for f in fields(Outputs)])
    settings = dict(**sensor, **mount, calibration=calibration, outputs=outputs)
    try:
        return SensorFile(**settings, path=path or None)
    except SensorFileError as exc:
        # the error names its key: find the key's line
        table, _, name = (exc.key or "").partition(".")
        sub, _, leaf = name.partition(".")
        line = _line_of(text, f"{table}.{sub}" if leaf else table, leaf or name) if exc.key else None
        if line and path:
            raise SensorFileError(f"{path}:{line}: {exc.detail}", key=exc.key, detail=exc.detail) from None
        raise


def _header_line(text: str, name: str) -> int | None:
    for n, line in enumerate(text.splitlines(), start=1):
        if re.match(rf"^\s*\[\s*{re.escape(name)}\s*[\].]", line):
            return n
    return None


def _read_calibration(text: str, path: str, table: dict) -> Calibration:
    top = _Reader(text, path, "calibration", table)
    values = {}
    for name in _CALIBRATED:
        if name not in top.data:
            continue
        sub = top.data.pop(name)
        if not isinstance(sub, dict):
            top.fail(name, f"must be a table with value and sigma ([calibration.{name}]), got {_toml_repr(sub)}")
        r = _Reader(text, path, f"calibration.{name}", sub)
        value, sigma = r.take("value", "number"), r.take("sigma", "number")
        if value is None or sigma is None:
            r.fail("value" if value is None else "sigma", "missing: a calibrated value needs both value and sigma")
        values[name] = Calibrated(value, sigma, r.take("drive", "str"), r.take("date", "date"))
        r.done(("value", "sigma", "drive", "date"))
    top.done([f"[calibration.{n}]" for n in _CALIBRATED])
    return Calibration(**values)


# --------------------------------------------------------------------------- writing
def _num(x: float) -> str:
    """A TOML float that reads back to the same double."""
    text = repr(float(x))
    return text if any(c in text for c in ".en") else text + ".0"


def _str(x: str) -> str:
    return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'


def format_sensor_file(s: SensorFile, *, header: str = "") -> str:
    """The sensor file's TOML text, each setting commented with its meaning and unit.

    Parameters
    ----------
    s : SensorFile
    header : str
        Comment lines put at the top (without the ``#``).

    Returns
    -------
    str
        Text that :func:`read_sensor_file` reads back to ``s`` (but its
        ``path``).
    """
    out = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    out += ["# mmbvel sensor file: `mmbvel sensor show FILE` says what it means.", "", "[sensor]"]
    out.append(f"vc = {_num(s.vc)}" if s.vc is not None else "# vc = 6.944")
    out[-1] += "   # nominal modulation (stroke) speed, > 0, in speed_unit (as designed; calibration.vc_scale corrects it)"
    out.append(f"speed_unit = {_str(s.speed_unit)}   # \"m/s\", \"km/h\" or \"mph\": the unit of vc and of u, v")
    out.append(f"stroke = {_str(s.stroke)}   # \"triangle\", \"cam\" (a cam not locked to the exposure) or "
               "\"locked-cam\" (a cam locked to it)")
    out.append(_optional("turn_share", s.turn_share, "a cam's turn share of the stroke period, [0, 0.45)"))
    out.append(_optional("exposure", s.exposure, "exposure time, s (corrects for the change of speed during it)"))
    out.append(_optional("fps", s.fps, "frame rate of a folder of frames, 1/s (a video's own by default)"))
    out += ["", "[mount]",
            f"rotation_deg = {_num(s.rotation_deg)}   # image axes from the default mount (image +x to the rear, "
            "+y to the right), deg CCW seen from above",
            f"mirror = {'true' if s.mirror else 'false'}   # the image y axis is flipped",
            f"camera_offset_m = [{_num(s.camera_offset[0])}, {_num(s.camera_offset[1])}]   # camera from the "
            "vehicle's reference point, m (forward, left)"]
    cal = s.calibration
    out += ["", "# [calibration.*]: what a calibration drive measured (`mmbvel calibrate`), each with its sigma"]
    comments = {"vc_scale": "the true vc over the nominal sensor.vc",
                "rotation_deg": "the mount's rotation on top of mount.rotation_deg, degrees",
                "turn_share": "the cam's turn share (in place of sensor.turn_share)",
                "clock_offset_s": "the reference's clock minus the frames', s (a record; tracking does not use it)"}
    for name in _CALIBRATED:
        c = getattr(cal, name)
        if c is None:
            continue
        out += ["", f"[calibration.{name}]   # {comments[name]}", f"value = {_num(c.value)}", f"sigma = {_num(c.sigma)}"]
        if c.drive is not None:
            out.append(f"drive = {_str(c.drive)}")
        if c.date is not None:
            out.append(f"date = {c.date}")
    o = s.outputs
    out += ["", "[outputs]",
            f"frame_id = {_str(o.frame_id)}   # ROS frame of the velocity (the vehicle's, the mount applied)",
            f"odom_frame_id = {_str(o.odom_frame_id)}   # ROS frame of the dead-reckoned pose",
            f"can_velocity_id = {o.can_velocity_id:#x}   # CAN id of the velocity message",
            f"can_status_id = {o.can_status_id:#x}   # CAN id of the status message (the time message's is the next)",
            f"can_extended_id = {'true' if o.can_extended_id else 'false'}   # 29-bit CAN ids"]
    return "\n".join(out) + "\n"


def _optional(key: str, x, comment: str) -> str:
    return f"{key} = {_num(x)}   # {comment}" if x is not None else f"# {key} =    # {comment}"


def sensor_template() -> str:
    """The commented template ``mmbvel sensor init`` writes: the default sensor, every key explained."""
    return format_sensor_file(SensorFile(vc=6.944), header=(
        "Edit vc (and its unit) to your sensor's; set stroke and turn_share for a cam; the mount's\n"
        "rotation and the camera's offset as fitted. `mmbvel calibrate` measures vc's scale, the\n"
        "rotation and the turn share on a drive with a reference speed and writes them below."))


def write_sensor_file(path, s: SensorFile, *, overwrite: bool = False, header: str = "") -> None:
    """Write a sensor file atomically (a temporary file in the same folder, then renamed over ``path``).

    Raises
    ------
    FileExistsError
        When ``path`` exists and ``overwrite`` is False.
    """
    text = format_sensor_file(s, header=header)
    parse_sensor_toml(tomllib.loads(text))  # never write what would not read back
    write_text_atomic(path, text, overwrite=overwrite)


def write_text_atomic(path, text: str, *, overwrite: bool = False) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder renamed over it: never half a file.

    Raises
    ------
    FileExistsError
        When ``path`` exists and ``overwrite`` is False.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} already exists; pass --overwrite to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def with_calibration(s: SensorFile, **values: Calibrated | None) -> SensorFile:
    """``s`` with the given calibrated values replaced (None removes one)."""
    return replace(s, calibration=replace(s.calibration, **values))
