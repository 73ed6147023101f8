"""Rival directions decided by the model fit: the V the spectrum holds, not a refusal of every strong rival."""

from __future__ import annotations

import dataclasses

from mmbvel import Estimator
from mmbvel.bench.accuracy import case_frames, make_cases
from mmbvel.estimator import EstimatorConfig
from mmbvel.estimator._rivals import _admissible
from mmbvel.estimator._result import EstimateResult

_NO_RIVALS = dataclasses.replace(EstimatorConfig(), ridge=dataclasses.replace(EstimatorConfig().ridge,
                                                                              rival_fits=False))


def _case(texture: str, feature: str, u: float):
    """The markings scenario's case (seed 2017) of ``texture`` and ``feature`` at about ``u`` km/h."""
    cases = [c for c in make_cases(scenario="markings", seed=2017)
             if c.texture == texture and c.feature == feature and abs(c.u - u) < 0.05]
    assert len(cases) == 1
    return cases[0]


def test_a_frame_alone_is_decided_when_one_v_explains_the_spectrum_clearly_best():
    """A manhole cover's lattice puts a rival as strong as a ridge: the V fitted from the ridges beats the rival's
    V on the samples near either, so the frame is valid (it was refused as ambiguous)."""
    case = _case("polyhaven_asphalt_02", "manhole", 47.75)
    frame = next(case_frames(case))
    refused = Estimator(25.0, config=_NO_RIVALS).estimate(frame)
    assert not refused.valid and refused.error.startswith("ambiguous ridges")
    r = Estimator(25.0).estimate(frame)
    assert r.valid, r.error
    assert abs(r.u - case.u) < 0.01 * case.u
    assert abs(r.u - case.u) < 3 * r.sigma_u


def test_a_decided_frame_reads_a_velocity_but_teaches_the_stream_nothing_of_its_cam():
    """The learning of a cam's turn share scores a frame's own fit; a frame whose V a rival's decision gave could
    be scored at a rival's V, so it is not (a clean frame is)."""
    decided = next(case_frames(_case("polyhaven_asphalt_02", "manhole", 47.75)))
    est = Estimator(25.0, learn_stroke=True)
    assert est.estimate(decided).valid
    assert est.learnt_share.frames == 0
    clean = next(case_frames(make_cases(scenario="ideal", seed=2017)[5]))
    est = Estimator(25.0, learn_stroke=True)
    assert est.estimate(clean).valid
    assert est.learnt_share.frames == 1


def test_on_a_stream_the_v_that_holds_within_the_vehicles_limits_is_taken():
    """A manhole cover's lattice: the seeds that hold within the change the vehicle allows from the last frame's
    estimate fit one V, which is taken; seen alone (no last estimate) the same frame stays refused, since a
    lattice can pull every seed to one wrong V."""
    case = _case("polyhaven_brown_mud_rocks_01", "manhole", 49.49)
    frames = list(case_frames(case))

    def third(config=None):
        est = Estimator(25.0, frame_interval=1 / 30, **({} if config is None else {"config": config}))
        first = [est.estimate(f) for f in frames[:2]]
        assert first[1].valid
        return est.estimate(frames[2])

    r = third()
    assert r.valid, r.error
    assert abs(r.u - case.u) < 0.05 * case.u  # not wrong (the bench's 5 %)
    assert abs(r.u - case.u) < 3 * r.sigma_u
    assert third(_NO_RIVALS).error.startswith("ambiguous ridges")
    assert Estimator(25.0).estimate(frames[2]).error.startswith("ambiguous ridges")


def test_a_contested_frame_whose_v_breaks_the_vehicles_limits_is_refused_not_wrong():
    """A manhole cover's lattice beside the return-stroke ridge (a rival 69 % as strong): its V reads 13 % slow one
    frame after a right reading; as no rival's V holds within the vehicle's limits either, the frame is refused."""
    case = _case("polyhaven_asphalt_05", "manhole", 95.30)
    frames = list(case_frames(case))

    def third(config):
        est = Estimator(25.0, frame_interval=1 / 30, config=config)
        first = [est.estimate(f) for f in frames[:2]]
        assert all(r.valid and abs(r.u - case.u) < 0.02 * case.u for r in first)
        return est.estimate(frames[2])

    r = third(EstimatorConfig())
    assert not r.valid and "beyond the vehicle's limits from the last estimate" in r.error
    wrong = third(_NO_RIVALS)  # the ridges alone
    assert wrong.valid and abs(wrong.u - case.u) > 0.1 * case.u


def test_a_v_beyond_the_vehicles_limits_from_the_last_estimate_is_no_candidate():
    def result(u, v, su=0.2, sv=0.2):
        return dataclasses.replace(EstimateResult.invalid("x", "spectral-fit"), u=u, v=v, sigma_u=su, sigma_v=sv,
                                   valid=True, error=None)

    limits = (0.35, 1.53, 1.53)  # km/h a frame at 30 frames/s: 0.3 g up, 1.3 g down, 1.3 g sideways
    prev = result(50.0, 0.0)
    assert _admissible(result(50.9, 0.5), (prev, 1, limits))  # 0.35 + 3 * 0.28
    assert not _admissible(result(51.5, 0.0), (prev, 1, limits))
    assert _admissible(result(51.5, 0.0), (prev, 3, limits))  # three frames since: 1.05 + 0.85
    assert _admissible(result(47.8, 0.0), (prev, 1, limits))
    assert not _admissible(result(36.0, 0.0), (prev, 1, limits))  # a lattice's V, 28 % slow
    assert not _admissible(result(50.0, 2.5), (prev, 1, limits))
    assert _admissible(result(36.0, 9.0), None)  # seen alone: no bound
