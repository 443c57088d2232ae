"""Latency percentiles and message-rate measurement for the simulation report."""

import json

import numpy as np
import pytest
from uneven_planner.nav.stats import percentiles, RateMeter


def test_percentiles_in_the_given_units():
    out = percentiles(range(1, 101))
    assert out == {'p50': pytest.approx(50.5), 'p95': pytest.approx(95.05), 'max': 100.0}
    assert all(isinstance(v, float) for v in out.values())


def test_empty_percentiles_are_none_and_json_safe():
    out = percentiles([])
    assert out == {'p50': None, 'p95': None, 'max': None}
    assert json.loads(json.dumps(out)) == out
    with pytest.raises(ValueError):
        percentiles([1.0, float('nan')])


def test_rate_over_a_window_and_the_whole_run():
    meter, whole = RateMeter(window=2.0), RateMeter(window=None)
    for stamp in np.arange(0.0, 10.0, 0.05):  # 20 Hz
        meter.tick(stamp)
        whole.tick(stamp)
    assert meter.rate() == pytest.approx(20.0)
    assert len(meter) in (40, 41) and len(whole) == 200
    for stamp in np.arange(10.0, 20.0, 0.1):  # then 10 Hz
        meter.tick(stamp)
        whole.tick(stamp)
    assert meter.rate() == pytest.approx(10.0)
    assert whole.rate() == pytest.approx(299 / 19.9)


def test_rate_is_zero_without_two_stamps_and_after_the_stream_stops():
    meter = RateMeter(window=1.0)
    assert meter.rate() == 0.0
    meter.tick(0.0)
    assert meter.rate() == 0.0
    meter.tick(0.1)
    assert meter.rate() == pytest.approx(10.0)
    assert meter.rate(now=5.0) == 0.0
    with pytest.raises(ValueError):
        RateMeter(window=0.0)
