"""The grey PNG decoder (mmbvel.io._png): libpng's pixels for every filter type, depth and size it takes; None
for every file it leaves to OpenCV; read_png and read_frame the same either way."""

import struct
import zlib

import cv2
import numpy as np
import pytest

from mmbvel.io import FrameReadError, read_frame, read_png
from mmbvel.io import _png

pytestmark = pytest.mark.skipif(not _png.fast_png(), reason="the PNG decoder's compiled part was not built")


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(body, zlib.crc32(kind)))


def _paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    return a if pa <= pb and pa <= pc else (b if pb <= pc else c)


def _filtered(rows: np.ndarray, bpp: int, types) -> bytes:
    """The scanlines of ``rows`` (h x rowbytes bytes) filtered as the PNG specification says, row r by
    ``types[r]``: an encoder of its own, so that every filter type is tried whatever libpng would choose."""
    out = bytearray()
    prev = np.zeros(rows.shape[1], np.int64)
    for r, row in enumerate(rows.astype(np.int64)):
        t = types[r % len(types)]
        line = []
        for i, x in enumerate(row):
            a = row[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            pred = (0, a, b, (a + b) // 2, _paeth(a, b, c))[t] if t <= 4 else 0  # (5: no such type)
            line.append((x - pred) % 256)
        out.append(t)
        out += bytes(line)
        prev = row
    return bytes(out)


def _make_png(img: np.ndarray, *, types=(0, 1, 2, 3, 4), colour=0, interlace=0, extra=(), idat_size=None, depth=None):
    """A PNG file of the grey ``img`` (uint8 or uint16) with the rows filtered by ``types`` in turn."""
    h, w = img.shape[:2]
    depth = depth or (16 if img.dtype == np.uint16 else 8)
    data = img.astype(">u2").view(np.uint8).reshape(h, -1) if img.dtype == np.uint16 else img.reshape(h, -1)
    z = zlib.compress(_filtered(data, max(depth // 8, 1) * (1 if colour == 0 else 3), types), 6)
    size = idat_size or len(z)
    idats = b"".join(_chunk(b"IDAT", z[i:i + size]) for i in range(0, len(z), size))
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, interlace)
    return (_png.PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + b"".join(_chunk(k, b) for k, b in extra) + idats
            + _chunk(b"IEND", b""))


def _libpng(data: bytes) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


@pytest.mark.parametrize("types", [(0,), (1,), (2,), (3,), (4,), (4, 3, 2, 1, 0)])
@pytest.mark.parametrize("shape", [(1, 1), (5, 3), (7, 33), (3, 257)])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_every_filter_type_depth_and_size_decodes_as_libpng(types, shape, dtype):
    rng = np.random.default_rng(3)
    hi = 256 if dtype == np.uint8 else 65536
    img = rng.integers(0, hi, size=shape).astype(dtype)
    img[:, : shape[1] // 2] = np.arange(shape[1] // 2, dtype=dtype) * 7  # a smooth part beside the noise
    data = _make_png(img, types=types, idat_size=97)  # several IDAT chunks
    ours = _png.decode_grey_png(data)
    ref = _libpng(data)
    assert ours is not None and ours.dtype == ref.dtype == dtype and ours.shape == shape
    np.testing.assert_array_equal(ours, ref)
    np.testing.assert_array_equal(ours, img)


@pytest.mark.parametrize("level", [0, 1, 6, 9])
def test_opencv_written_frames_decode_as_opencv_reads_them(tmp_path, level):
    rng = np.random.default_rng(level)
    frames = [cv2.GaussianBlur(rng.integers(0, 256, (192, 256)).astype(np.uint8), (5, 5), 1.2),
              rng.integers(0, 65536, (48, 64)).astype(np.uint16)]
    for k, frame in enumerate(frames):
        p = tmp_path / f"f{k}.png"
        cv2.imwrite(str(p), frame, [cv2.IMWRITE_PNG_COMPRESSION, level])
        ours = _png.decode_grey_png(p.read_bytes())
        assert ours is not None
        np.testing.assert_array_equal(ours, cv2.imread(str(p), cv2.IMREAD_UNCHANGED))
        np.testing.assert_array_equal(read_png(str(p)), frame)
        np.testing.assert_array_equal(read_frame(p), frame)


def test_pillow_adaptive_filters_decode(tmp_path):
    from PIL import Image

    rng = np.random.default_rng(7)
    img = cv2.GaussianBlur(rng.integers(0, 256, (120, 160)).astype(np.uint8), (7, 7), 2.0)
    p = tmp_path / "pil.png"
    Image.fromarray(img).save(p, optimize=True)
    np.testing.assert_array_equal(_png.decode_grey_png(p.read_bytes()), img)


def _tamper(data: bytes, offset: int) -> bytes:
    b = bytearray(data)
    b[offset] ^= 0x40
    return bytes(b)


def test_files_it_does_not_take_go_to_opencv():
    rng = np.random.default_rng(11)
    img = rng.integers(0, 256, (6, 9)).astype(np.uint8)
    good = _make_png(img)
    rgb = cv2.imencode(".png", np.dstack([img, img[::-1], img[:, ::-1]]))[1].tobytes()
    cases = {
        "colour": rgb,
        "interlaced": _make_png(img, interlace=1),
        "4-bit": _make_png(img, depth=4),
        "transparency": _make_png(img, extra=[(b"tRNS", b"\x00\x05")]),
        "gamma": _make_png(img, extra=[(b"gAMA", struct.pack(">I", 45455))]),
        "the image data": _tamper(good, len(good) - 20),  # inside IDAT's zlib stream
        "IHDR's CRC": _tamper(good, 8 + 8 + 13),
        "IDAT before IHDR": _png.PNG_SIGNATURE + good[33:-12] + good[8:33] + good[-12:],
        "truncated": good[:-20],
        "no IEND": good[:-12],
        "trailing bytes": good + b"\x00" * 4,
        "an unknown filter type": _make_png(img, types=(5,)),
        "not a PNG": b"GIF89a" + b"\x00" * 40,
    }
    # an image stream that inflates past the header's size (a decompression bomb's shape) stops at the size
    big = _make_png(np.zeros((400, 400), np.uint8), types=(0,))
    header = struct.pack(">IIBBBBB", 9, 6, 8, 0, 0, 0, 0)
    cases["inflating past its size"] = (_png.PNG_SIGNATURE + _chunk(b"IHDR", header) + big[33:])
    for name, data in cases.items():
        assert _png.decode_grey_png(data) is None, name
    # an empty IDAT chunk among the others, and harmless chunks (text, physical size), are read past
    split = _make_png(img, idat_size=20)
    first = 33 + 12 + 20
    np.testing.assert_array_equal(_png.decode_grey_png(split[:first] + _chunk(b"IDAT", b"") + split[first:]), img)
    text = _make_png(img, extra=[(b"tEXt", b"Comment\x00mmbvel"), (b"pHYs", struct.pack(">IIB", 3780, 3780, 1))])
    np.testing.assert_array_equal(_png.decode_grey_png(text), img)


def test_read_png_takes_opencv_for_colour_and_names_a_damaged_file(tmp_path):
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (16, 24, 3)).astype(np.uint8)
    p = tmp_path / "rgb.png"
    cv2.imwrite(str(p), img)
    np.testing.assert_array_equal(read_png(str(p)), cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
    good = _make_png(rng.integers(0, 256, (16, 24)).astype(np.uint8))
    bad = tmp_path / "crc.png"
    bad.write_bytes(_tamper(good, len(good) - 20))
    with pytest.raises(FrameReadError, match="not a readable image"):
        read_png(str(bad))
    short = tmp_path / "short.png"
    short.write_bytes(good[:-20])
    with pytest.raises(FrameReadError, match="truncated PNG"):
        read_png(str(short))
    with pytest.raises(FrameReadError, match="no such file"):
        read_png(str(tmp_path / "missing.png"))


def test_without_the_compiled_part_opencv_decodes_the_same(tmp_path, monkeypatch):
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (30, 40)).astype(np.uint8)
    p = tmp_path / "f.png"
    p.write_bytes(_make_png(img))
    fast = read_png(str(p))
    monkeypatch.setattr(_png, "_cpng", None)
    assert not _png.fast_png() and _png.decode_grey_png(p.read_bytes()) is None
    np.testing.assert_array_equal(read_png(str(p)), fast)
    np.testing.assert_array_equal(read_frame(p), img)
