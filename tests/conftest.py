"""Shared fixtures: textures and a frame renderer with the benchmark's conventions."""

import numpy as np
import pytest

from mmbvel.sim import MotionState, SensorConfig, load_texture, render_frame


@pytest.fixture(scope="session")
def textures():
    """A few bundled real road photos, loaded once."""
    names = ["polyhaven_asphalt_02", "polyhaven_asphalt_floor", "skimage_gravel", "polyhaven_aerial_asphalt_01"]
    return {n: load_texture(n) for n in names}


@pytest.fixture(scope="session")
def render(textures):
    """render(texture_name, u, v, half_stroke=40, noise=2, seed=0, **sensor_kw) -> uint8 frame at vc = 25 km/h."""

    def _render(name, u, v, *, half_stroke=40.0, noise=2.0, seed=0, vc=25.0, origin=None, **sensor_kw):
        rng = np.random.default_rng(seed)
        sensor = SensorConfig(vc=vc, noise_sigma=noise, **sensor_kw).with_half_stroke(half_stroke)
        if origin is None:
            origin = tuple(rng.uniform(0, 1024, size=2))
        return render_frame(textures[name], sensor, MotionState(u=u, v=v, origin=origin), rng=rng)

    return _render


@pytest.fixture
def spy(monkeypatch):
    """``spy(obj, name, keep=None)``: ``obj.name`` still called, and what ``keep`` takes of each call's result (the
    result itself by default) appended to the list returned; undone after the test."""

    def _spy(obj, name, keep=None):
        seen = []
        original = getattr(obj, name)

        def wrapper(*args, **kwargs):
            out = original(*args, **kwargs)
            seen.append(out if keep is None else keep(out))
            return out

        monkeypatch.setattr(obj, name, wrapper)
        return seen

    return _spy

