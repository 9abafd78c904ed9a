"""The soak report's slope fits: their standard errors cover the true slope as often as they
claim, also when the samples are a sawtooth (correlated residuals), and the aim is judged
against the interval, not the bare slope."""

from __future__ import annotations

import numpy as np

from app.bench.soak_stats import fit_slope, fit_slope_hac, judge, minute_minima, slope_report


def _sawtooth_run(rng: np.random.Generator, slope_h: float, minutes: float = 10.0):
    """RSS every 5 s: a drift of slope_h MB/h, plus an episode's recording that grows up to
    ~3 MB over a random 30-120 s and is given back at its reset, plus 0.3 MB of noise."""
    t = np.arange(0.0, 60.0 * minutes, 5.0)
    saw = np.zeros_like(t)
    start, length = 0.0, rng.uniform(30, 120)
    for i, ti in enumerate(t):
        if ti - start >= length:
            start, length = ti, rng.uniform(30, 120)
        saw[i] = 3.0 * (ti - start) / 120.0
    return t, 300.0 + slope_h * t / 3600.0 + saw + rng.normal(0.0, 0.3, len(t))


def test_plain_fit_is_exact_on_a_line_and_its_error_matches_the_textbook():
    x = np.arange(10.0)
    assert fit_slope(x, 2.0 * x + 1.0).slope == 2.0
    rng = np.random.default_rng(1)
    y = 0.5 * x + rng.normal(0, 1, 10)
    f = fit_slope(x, y)
    a, cov = np.polyfit(x, y, 1, cov="unscaled")
    resid = y - np.polyval(a, x)
    assert np.isclose(f.slope, a[0])
    assert np.isclose(f.se, np.sqrt(cov[0, 0] * (resid @ resid) / 8))
    assert np.isnan(fit_slope([1.0, 2.0], [1.0, 2.0]).slope)


def test_hac_interval_covers_the_drift_of_a_sawtooth_about_95_percent_and_ols_does_not():
    rng = np.random.default_rng(0)
    hits_hac = hits_ols = 0
    runs = 300
    for _ in range(runs):
        t, y = _sawtooth_run(rng, slope_h=20.0)
        f = fit_slope_hac(t / 3600.0, y, lag=24)
        lo, hi = f.ci95()
        hits_hac += lo <= 20.0 <= hi
        half_ols = 1.97 * f.se_ols
        hits_ols += f.slope - half_ols <= 20.0 <= f.slope + half_ols
    # Measured (seeds 0-2): 0.98-0.99 with Newey-West, 0.68-0.75 with the plain error.
    assert hits_hac / runs > 0.9
    assert hits_ols / runs < 0.8


def test_minute_minima_use_only_complete_kept_minutes():
    t = np.arange(0.0, 305.0, 5.0)  # 0 .. 300 s: minutes 0-4 complete, minute 5 one sample
    y = t.copy()
    keep = t >= 60.0
    x, m = minute_minima(t, y, keep, 5.0)
    assert np.allclose(x * 60.0, [1.5, 2.5, 3.5, 4.5])
    assert np.allclose(m, [60.0, 120.0, 180.0, 240.0])


def test_the_aim_is_met_only_when_the_whole_interval_is_below_it():
    rng = np.random.default_rng(3)
    t, y = _sawtooth_run(rng, slope_h=0.0, minutes=10.0)
    ep = (t // 45).astype(int) + 1
    keep = t >= 60.0
    ten = slope_report(t, y, ep, keep, 5.0, aim=5.0)
    # Ten minutes of a flat sawtooth: the interval is tens of MB/h wide, so not shown.
    assert ten.verdict == "not shown", ten
    lo, hi = ten.all_samples.ci95()
    assert lo < 0.0 < hi and hi > 5.0
    t, y = _sawtooth_run(rng, slope_h=0.0, minutes=600.0)
    ep = (t // 45).astype(int) + 1
    long = slope_report(t, y, ep, t >= 60.0, 5.0, aim=5.0)
    assert long.verdict == "met", long
    t, y = _sawtooth_run(rng, slope_h=200.0, minutes=30.0)
    ep = (t // 45).astype(int) + 1
    leak = slope_report(t, y, ep, t >= 60.0, 5.0, aim=5.0)
    assert leak.verdict == "not met", leak
    assert judge(ten.all_samples, ten.minima, aim=1e6)[0] == "met"
