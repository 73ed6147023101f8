"""The Cramer-Rao bound of spectral-fit's model with a cam's share and phase known, or left free."""

import math

import numpy as np
import pytest

from mmbvel.estimator import LockedCam, UnlockedCam, fisher_bound
from mmbvel.sim import SensorConfig, load_texture, render_frame

VC = 25.0


def _cam_frame(u=50.0, v=2.0, share=0.15, phase=0.0, seed=3):
    sensor = SensorConfig(vc=VC, noise_sigma=3.0, profile="cam", turn_fraction=share, phase=phase).with_half_stroke(
        40.0)
    return render_frame(load_texture("polyhaven_asphalt_04"), sensor, u=u, v=v, rng=seed)


def _sigma_u(cov):
    return math.sqrt(cov[0, 0])


def test_an_unlocked_cam_at_phase_0_has_the_locked_cams_bound():
    frame = _cam_frame()
    locked = fisher_bound(frame, VC, 50.0, 2.0, 40.0, stroke=LockedCam(0.15))
    unlocked = fisher_bound(frame, VC, 50.0, 2.0, 40.0, stroke=UnlockedCam(0.15), phase=0.0)
    np.testing.assert_array_equal(locked, unlocked)
    assert np.isfinite(locked).all() and locked[0, 0] > 0


@pytest.mark.parametrize("phase", [0.0, 0.3])
def test_a_free_share_and_phase_widen_the_bound(phase):
    frame = _cam_frame(phase=phase)
    args = (frame, VC, 50.0, 2.0, 40.0)
    known = _sigma_u(fisher_bound(*args, stroke=UnlockedCam(0.15), phase=phase))
    share = _sigma_u(fisher_bound(*args, stroke=UnlockedCam(0.15), phase=phase, free=("share",)))
    both = _sigma_u(fisher_bound(*args, stroke=UnlockedCam(0.15), phase=phase, free=("share", "phase")))
    # profiling out a parameter never shrinks the bound; a cam's share trades against u (its turns shorten
    # the stroke), so leaving it free widens sigma_u clearly
    assert known < share <= both * (1 + 1e-9)
    assert 1.05 < share / known < 3.0


@pytest.mark.parametrize("free", [("share",), ("share", "phase")])
def test_the_free_parameters_rows_do_not_hang_on_their_step(monkeypatch, free):
    """Each free parameter's row is a central difference of the model: halving its step barely moves the bound
    (the model is smooth in the share and the phase), so the difference measures the derivative."""
    from mmbvel.estimator import _bound

    frame = _cam_frame(phase=0.3)
    args = (frame, VC, 50.0, 2.0, 40.0)
    kw = dict(stroke=UnlockedCam(0.15), phase=0.3, free=free)
    at_default = _sigma_u(fisher_bound(*args, **kw))
    monkeypatch.setattr(_bound, "FREE_STEPS", {k: 0.5 * x for k, x in _bound.FREE_STEPS.items()})
    halved = _sigma_u(fisher_bound(*args, **kw))
    assert halved == pytest.approx(at_default, rel=0.02)
    monkeypatch.setattr(_bound, "FREE_STEPS", {k: 4.0 * x for k, x in _bound.FREE_STEPS.items()})
    assert _sigma_u(fisher_bound(*args, **kw)) != pytest.approx(at_default, rel=1e-6)  # the step is used


@pytest.mark.parametrize("kw,match", [
    (dict(stroke=UnlockedCam(0.1), free=("speed",)), "free takes each of share, phase"),
    (dict(stroke=UnlockedCam(0.1), free=("share", "share")), "at most once"),
    (dict(free=("share",)), "only for a cam"),
    (dict(stroke=UnlockedCam()), "with its turn share"),
    (dict(stroke=LockedCam(0.1), phase=0.2), "an unlocked cam's"),
])
def test_a_bound_that_cannot_be_taken_says_why(kw, match):
    frame = _cam_frame()
    with pytest.raises(ValueError, match=match):
        fisher_bound(frame, VC, 50.0, 2.0, 40.0, **kw)
