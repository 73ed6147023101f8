"""A cam's turn share from its frames alone, where the likelihood summed over the frames peaks."""

import math

import numpy as np
import pytest

from mmbvel.estimator import Estimator, TurnShareProfile, turn_share_from_frames

VC = 6.944  # m/s (25 km/h)


def _frames(texture, share, n, *, locked, seed, shape=(192, 256)):
    """``n`` seeded cam frames of ``share`` at random speeds, the stroke locked (phase 0) or at a random phase."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        sensor = SensorConfig(vc=VC, speed_unit="m/s", shape=shape, noise_sigma=float(rng.uniform(2, 6)),
                              profile="cam", turn_fraction=share,
                              phase=0.0 if locked else float(rng.uniform())).with_half_stroke(40.0 * shape[1] / 256)
        motion = MotionState(u=float(rng.uniform(4, 25)), v=float(rng.uniform(-1, 1)),
                             origin=tuple(rng.uniform(0, 2000, 2)))
        out.append(render_frame(texture, sensor, motion, rng=rng))
    return out


@pytest.fixture(scope="module")
def locked_frames(textures):
    return _frames(textures["polyhaven_asphalt_02"], 0.1, 40, locked=True, seed=7)


def test_a_locked_cams_share_comes_from_its_frames(locked_frames):
    prof = turn_share_from_frames(locked_frames, VC, locked=True)
    assert isinstance(prof, TurnShareProfile) and prof.error is None, prof
    # measured: 40 frames of 256 x 192 give the share to about 0.01
    assert abs(prof.turn_share - 0.1) < 0.03, prof
    assert 0 < prof.sigma < 0.03 and math.isfinite(prof.sigma)
    assert prof.n_frames >= 35 and len(prof.deviance) == len(prof.shares) and max(prof.deviance) == 0.0
    # a larger share reads u slower: about -13 % of u per unit of share
    assert -0.3 < prof.u_slope < -0.05


def test_the_share_does_not_depend_on_vcs_unit(locked_frames):
    frames = locked_frames[:12]
    a = turn_share_from_frames(frames, VC, locked=True, shares=(0.05, 0.1, 0.15))
    b = turn_share_from_frames(frames, VC * 3.6, locked=True, shares=(0.05, 0.1, 0.15))
    assert a.error is None and b.error is None
    assert b.turn_share == pytest.approx(a.turn_share, abs=1e-4)
    assert b.n_frames == a.n_frames


def test_an_unlocked_cams_share_comes_from_its_frames(textures):
    frames = _frames(textures["polyhaven_asphalt_02"], 0.15, 20, locked=False, seed=8, shape=(96, 128))
    prof = turn_share_from_frames(frames, VC, locked=False, shares=(0.05, 0.1, 0.15, 0.2, 0.25))
    assert prof.error is None, prof
    # coarse: 20 small frames, the phase fitted in each
    assert abs(prof.turn_share - 0.15) < 0.05 and 0 < prof.sigma < 0.05, prof


def test_too_few_frames(locked_frames):
    with pytest.raises(ValueError, match="at least 10 frames"):
        turn_share_from_frames(locked_frames[:9], VC, locked=True)


def test_frames_with_no_v_give_no_share():
    rng = np.random.default_rng(3)
    frames = [rng.normal(128, 20, (192, 256)).clip(0, 255).astype(np.uint8) for _ in range(10)]
    prof = turn_share_from_frames(frames, VC, locked=True, shares=(0.0, 0.1, 0.2))
    assert prof.turn_share is None and prof.sigma is None and "frames held" in prof.error


def test_the_shares_must_be_an_even_grid(locked_frames):
    with pytest.raises(ValueError, match="evenly spaced"):
        turn_share_from_frames(locked_frames[:10], VC, locked=True, shares=(0.0, 0.1, 0.3))
    with pytest.raises(ValueError, match="turn fraction"):
        turn_share_from_frames(locked_frames[:10], VC, locked=True, shares=(0.1, 0.3, 0.5))


def test_share_profile_leaves_the_stream_alone(locked_frames):
    est = Estimator(VC)
    first = est.estimate(locked_frames[0])
    prof = est.share_profile(locked_frames[1], (0.05, 0.1, 0.15), locked=True)
    assert prof is not None and np.isfinite(prof.deviance).all() and prof.n > 0
    assert est.previous == first
    with pytest.raises(ValueError, match="spectral-fit"):
        Estimator(VC, "proposed").share_profile(locked_frames[0], (0.0, 0.1, 0.2), locked=True)


def test_the_profiles_radial_groups(locked_frames):
    frames = locked_frames[:12]
    shares = (0.05, 0.1, 0.15)
    default = turn_share_from_frames(frames, VC, locked=True, shares=shares)
    eight = turn_share_from_frames(frames, VC, locked=True, shares=shares, groups=8)
    four = turn_share_from_frames(frames, VC, locked=True, shares=shares, groups=4)
    assert default.turn_share == eight.turn_share and default.deviance == eight.deviance  # the estimate's 8
    assert four.error is None and four.turn_share != eight.turn_share
    with pytest.raises(ValueError, match="groups"):
        turn_share_from_frames(frames, VC, locked=True, shares=shares, groups=0)


def test_next_to_zero_the_peak_is_a_parabola_in_the_shares_square():
    """Next to 0 a turn moves the model as the share's square: a deviance that is a parabola in s^2 (peaking at
    0.05) is read at its peak, where the vertex of the parabola in s would read 0.03."""
    from mmbvel.estimator._share_profile import _peak

    shares = np.array([0.0, 0.05, 0.1, 0.15])
    rng = np.random.default_rng(0)
    dev = -1e6 * (shares**2 - 0.05**2) ** 2 + rng.normal(0.0, 1e-3, (30, 4))  # 30 frames, nearly the same
    share, sigma, j = _peak(shares, dev, dev.sum(axis=0), 1, scale=1.0)
    assert j == 1 and share == pytest.approx(0.05, abs=1e-3) and math.isfinite(sigma)
    a, b, _ = np.polyfit(shares[:3], dev.sum(axis=0)[:3], 2)
    assert -b / (2 * a) == pytest.approx(0.03, abs=2e-3)  # what the parabola in s says
    # away from 0 the parabola stays one in s: a deviance quadratic in s about 0.15 is read there
    dev = -1e4 * (shares - 0.12) ** 2 * np.ones((30, 1))
    assert _peak(shares, dev, dev.sum(axis=0), 2, scale=1.0)[0] == pytest.approx(0.12, abs=1e-6)
