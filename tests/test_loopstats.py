"""The loop's timing statistics in fixed memory against the exact ones on the whole list."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.loopstats import LogHistogram, TimingStats


def test_histogram_percentiles_are_within_half_a_bin_of_the_exact_ones():
    rng = np.random.default_rng(4)
    values = np.concatenate([rng.lognormal(-3, 1.0, 20000), rng.uniform(30, 90, 5000)])  # host_ms, latency-like
    h = LogHistogram()
    for v in values:
        h.add(float(v))
    h.add(math.nan)  # not a sample
    assert h.n == len(values)
    half_bin = 10 ** (1 / (2 * h.per_decade)) - 1
    for q in (1, 50, 90, 99, 99.9):
        exact = float(np.percentile(values, q, method="inverted_cdf"))
        assert h.percentile(q) == pytest.approx(exact, rel=half_bin * 1.01)
    assert len(h.counts) == 18001  # fixed: 9 decades at 2000 bins, whatever the run's length


def test_timing_stats_against_the_lists_they_replace():
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.0009, 0.0011, 3000))
    host = rng.lognormal(-3, 0.5, 3000)
    host[::200] = 5.0  # over the 1 ms period
    latency = np.where(np.arange(3000) % 3 == 0, np.nan, rng.uniform(60, 95, 3000))
    stats = TimingStats(1e-3)
    for a, b, c in zip(t, host, latency):
        stats.add(float(a), float(b), float(c))
    s = stats.summary()
    assert s["deadlines_missed"] == int(np.sum(host > 1.0)) == 15
    assert s["period_jitter_ms"] == pytest.approx(np.std(np.diff(t)) * 1e3, rel=1e-9)
    assert s["period_ms_max"] == pytest.approx(np.max(np.diff(t)) * 1e3, rel=1e-12)
    ok = latency[~np.isnan(latency)]
    assert s["latency_ms_p50"] == pytest.approx(np.percentile(ok, 50), rel=2e-3)
    assert s["latency_ms_p99"] == pytest.approx(np.percentile(ok, 99), rel=2e-3)
    assert s["host_ms_p99"] == pytest.approx(np.percentile(host, 99), rel=2e-3)


def test_no_samples_no_keys():
    assert TimingStats(0.01).summary() == {}
    assert math.isnan(LogHistogram().percentile(50))
