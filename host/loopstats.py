"""The loop's timing statistics in fixed memory, fed one step at a time.

A run of an hour at 1 kHz has 3.6 million steps: the loop keeps no list of them. Latency
percentiles come from a log-spaced histogram (:class:`LogHistogram`: 2000 bins a decade,
so a percentile is within 0.06 % of the exact one), the period's jitter from running sums.
"""

from __future__ import annotations

import array
import math


class LogHistogram:
    """Counts of positive values in log-spaced bins from ``lo`` to ``hi`` (values outside
    land in the end bins; zero and below in the first). Percentiles are a bin's geometric
    centre, so their relative error is at most half a bin: 10^(1/(2·bins_per_decade)) − 1."""

    __slots__ = ("lo", "per_decade", "counts", "n", "_log_lo", "_last")

    def __init__(self, lo: float = 1e-4, hi: float = 1e5, bins_per_decade: int = 2000) -> None:
        self.lo, self.per_decade = lo, bins_per_decade
        self._log_lo = math.log10(lo)
        nbins = int(round((math.log10(hi) - self._log_lo) * bins_per_decade)) + 1
        self.counts = array.array("q", bytes(8 * nbins))
        self._last = nbins - 1
        self.n = 0

    def add(self, value: float) -> None:
        if value != value:  # NaN: not a sample
            return
        if value <= self.lo:
            i = 0
        else:
            i = int((math.log10(value) - self._log_lo) * self.per_decade)
            if i > self._last:
                i = self._last
        self.counts[i] += 1
        self.n += 1

    def percentile(self, q: float) -> float:
        """The q-th percentile (0..100), NaN when empty."""
        if not self.n:
            return math.nan
        rank = max(1, math.ceil(q / 100.0 * self.n))
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank:
                return 10 ** (self._log_lo + (i + 0.5) / self.per_decade)
        return math.nan  # pragma: no cover (rank <= n)


class TimingStats:
    """What ``summary.json`` says about timing: capture→command latency (loop clock), host
    processing (wall clock), deadlines missed, and the period's jitter and maximum."""

    __slots__ = ("period_ms", "latency", "host", "deadlines_missed", "_last_t", "_n_dt", "_mean_dt", "_m2_dt",
                 "_max_dt")

    def __init__(self, period_s: float) -> None:
        self.period_ms = period_s * 1e3
        self.latency = LogHistogram()
        self.host = LogHistogram()
        self.deadlines_missed = 0
        self._last_t: float | None = None
        self._n_dt = 0
        self._mean_dt = 0.0
        self._m2_dt = 0.0  # Welford's running sum of squared deviations
        self._max_dt = -math.inf

    def add(self, t_s: float, host_ms: float, latency_ms: float) -> None:
        self.host.add(host_ms)
        if host_ms > self.period_ms:
            self.deadlines_missed += 1
        if latency_ms == latency_ms:
            self.latency.add(latency_ms)
        last, self._last_t = self._last_t, t_s
        if last is not None:
            dt = t_s - last
            self._n_dt += 1
            delta = dt - self._mean_dt
            self._mean_dt += delta / self._n_dt
            self._m2_dt += delta * (dt - self._mean_dt)
            if dt > self._max_dt:
                self._max_dt = dt

    def summary(self) -> dict[str, float]:
        out: dict[str, float] = {}
        if self.latency.n:
            out["latency_ms_p50"] = self.latency.percentile(50)
            out["latency_ms_p99"] = self.latency.percentile(99)
        if self.host.n:
            out["host_ms_p50"] = self.host.percentile(50)
            out["host_ms_p99"] = self.host.percentile(99)
            out["deadlines_missed"] = self.deadlines_missed
        if self._n_dt > 1:
            out["period_jitter_ms"] = math.sqrt(max(self._m2_dt, 0.0) / self._n_dt) * 1e3
            out["period_ms_max"] = self._max_dt * 1e3
        return out
