"""domain.scan: the one rule that turns a laser scan into the policy's 24 ranges (REP 117 / LDS-01 no-return
semantics, beams chosen by angle for any resolution, start angle and direction)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domain.scan import OBS_ANGLES, OBS_BEAMS, OBS_RANGE_MAX, beam_indices, observation_ranges, valid_returns

DEG = math.pi / 180


def test_the_observation_is_24_beams_every_15_degrees_and_3_5_m():
    assert OBS_BEAMS == 24 and OBS_RANGE_MAX == 3.5
    np.testing.assert_allclose(OBS_ANGLES, np.arange(0, 360, 15) * DEG)


def test_only_finite_positive_readings_within_the_limits_are_returns():
    readings = np.array([0.0, -0.5, np.inf, -np.inf, np.nan, 0.119, 0.12, 1.0, 3.5, 3.51, 1e6], dtype=np.float32)
    ok = valid_returns(readings, 0.12, 3.5)
    assert ok.tolist() == [False, False, False, False, False, False, True, True, True, False, False]
    assert ok.shape == readings.shape and ok.dtype == bool


def test_a_zero_is_no_return_even_where_range_min_is_zero():
    # some drivers publish range_min 0.0; a 0.0 reading is still "nothing measured" (LDS-01), never an obstacle
    assert valid_returns(np.array([0.0, 0.05]), 0.0, 3.5).tolist() == [False, True]


@pytest.mark.parametrize("n, angle_min, inc, expected", [
    (360, 0.0, DEG, list(range(0, 360, 15))),                                    # LDS-01
    (360, -math.pi, DEG, [(180 + 15 * k) % 360 for k in range(24)]),             # a -180..180 deg scanner
    (360, 0.0, -DEG, [(360 - 15 * k) % 360 for k in range(24)]),                 # chronological order: -1 deg steps
    (720, 0.0, 0.5 * DEG, list(range(0, 720, 30))),                              # 0.5 deg resolution
    (720, -math.pi, 0.5 * DEG, [(360 + 30 * k) % 720 for k in range(24)]),
    (720, math.pi, -0.5 * DEG, [(360 - 30 * k) % 720 for k in range(24)]),
])
def test_beams_are_chosen_by_angle(n, angle_min, inc, expected):
    assert beam_indices(n, angle_min, inc).tolist() == expected


def test_the_nearest_beam_is_chosen_when_no_beam_lies_on_the_angle():
    # 400 beams of 0.9 deg: 15 deg lies between beams 16 (14.4) and 17 (15.3); 17 is nearer
    assert beam_indices(400, 0.0, 0.9 * DEG)[1] == 17
    # beams at half-degree offsets from the start angle
    assert beam_indices(360, 0.4 * DEG, DEG)[:2].tolist() == [0, 15]


@pytest.mark.parametrize("n, inc", [(0, DEG), (360, 0.0), (360, math.nan), (360, math.inf)])
def test_a_scan_that_cannot_be_indexed_is_refused(n, inc):
    with pytest.raises(ValueError):
        beam_indices(n, 0.0, inc)


def test_no_returns_read_3_5_m_and_returns_pass_through():
    ranges = np.full(360, 2.0, dtype=np.float32)
    ranges[0], ranges[15], ranges[30], ranges[45], ranges[60] = 0.0, np.inf, np.nan, 0.05, 4.0
    ranges[75] = 0.7
    obs = observation_ranges(ranges, 0.0, DEG, 0.12, 3.5)
    assert obs.dtype == np.float32 and obs.shape == (24,)
    assert obs[:6].tolist() == pytest.approx([3.5, 3.5, 3.5, 3.5, 3.5, 0.7])
    assert np.all(obs[6:] == np.float32(2.0))


def test_returns_beyond_3_5_m_of_a_longer_range_scanner_are_clipped():
    ranges = np.full(360, 6.0, dtype=np.float32)  # a 12 m scanner sees the walls at 6 m
    ranges[15] = 0.13  # under this scanner's 0.15 m minimum: no return
    obs = observation_ranges(ranges, 0.0, DEG, 0.15, 12.0)
    assert obs[0] == 3.5 and obs[1] == 3.5 and np.all(obs == 3.5)


def test_batches_of_scans_keep_their_leading_shape():
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.2, 3.0, size=(4, 5, 360)).astype(np.float32)
    ranges[1, 2, 90] = 0.0
    obs = observation_ranges(ranges, 0.0, DEG, 0.12, 3.5)
    assert obs.shape == (4, 5, 24)
    np.testing.assert_array_equal(obs[0, 0], ranges[0, 0, ::15])
    assert obs[1, 2, 6] == 3.5


def test_the_input_is_not_modified():
    ranges = np.zeros(360, dtype=np.float32)
    observation_ranges(ranges, 0.0, DEG, 0.12, 3.5)
    assert not ranges.any()
