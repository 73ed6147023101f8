"""The per-size set-up is built once and shared; a frame is estimated with one BLAS thread."""

import threading

import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

import mmbvel
from mmbvel.estimator import Estimator
from mmbvel.estimator import _fit, _frontend, _periodic
from mmbvel.sim import MotionState, SensorConfig, load_texture, render_frame


@pytest.fixture(scope="module")
def frames():
    rng = np.random.default_rng(11)
    tex = load_texture("polyhaven_asphalt_02")
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0, shape=(96, 128)).with_half_stroke(20.0)
    return [render_frame(tex, sensor, MotionState(u=30.0 + 2 * k, v=1.0, origin=(17.0 * k, 5.0 * k)), rng=rng)
            for k in range(6)]


def _values(r):
    return (r.valid, r.u, r.v, r.sigma_u, r.sigma_v, r.quality)


def test_one_shot_estimates_equal_a_reused_estimator_and_share_its_set_up(frames):
    reused = Estimator(25.0)
    expected = []
    for f in frames:
        reused.reset()
        expected.append(_values(reused.estimate(f)))
    before = (_band_grids_hits(), _periodic._packed_tables.cache_info().hits, _fit._cubature.cache_info().hits)
    got = [_values(mmbvel.estimate(f, 25.0)) for f in frames]
    after = (_band_grids_hits(), _periodic._packed_tables.cache_info().hits, _fit._cubature.cache_info().hits)
    assert got == expected
    assert all(a >= b + len(frames) for a, b in zip(after, before))  # every call found its set-up built


def _band_grids_hits():
    return _frontend._band_grids.cache_info().hits


def test_shared_tables_are_read_only(frames):
    est = Estimator(25.0)
    est.estimate(frames[0])
    band = est.front_end.band
    for a in (band.maps, band.grid.map_x, band.samples.tiers[0][2], est.fit_stage._blur):
        assert not a.flags.writeable
    assert not _periodic._packed_tables(frames[0].shape).dft_rows.flags.writeable


def test_estimators_in_threads_read_as_they_do_alone(frames):
    alone = []
    for _ in range(2):
        e = Estimator(25.0)
        alone.append([_values(e.estimate(f)) for f in frames])
    got = [None, None]

    def run(i):
        e = Estimator(25.0)
        got[i] = [_values(e.estimate(f)) for f in frames * 3][-len(frames):]

    # every frame again, twice more: the threads overlap on the shared tables and their own buffers
    workers = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    e = Estimator(25.0)
    want = [_values(e.estimate(f)) for f in frames * 3][-len(frames):]
    assert got[0] == want and got[1] == want


def _blas_threads():
    return [lib.num_threads for lib in ThreadpoolController().select(user_api="blas").lib_controllers]


def test_a_frame_is_estimated_with_one_blas_thread_and_the_count_restored(frames):
    ctl = ThreadpoolController()
    if not ctl.select(user_api="blas").lib_controllers:
        pytest.skip("no controllable BLAS library loaded")
    seen = []
    est = Estimator(25.0)
    spectrum = est.front_end.spectrum

    def watched(frame):
        seen.append(_blas_threads())
        return spectrum(frame)

    est.front_end.spectrum = watched
    with ctl.limit(limits=2, user_api="blas"):
        assert set(_blas_threads()) == {2}
        est.estimate(frames[0])
        assert set(_blas_threads()) == {2}  # restored
    assert seen and set(seen[0]) == {1}
