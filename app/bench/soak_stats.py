"""The RSS slope of a soak run, with its uncertainty, and the aim judged against it.

Why not just a least-squares slope: over a 10-minute run the resident set is a sawtooth (an
open recording grows until its episode ends, a flood adds threads and buffers for a while)
on top of whatever drifts, so neighbouring samples are not independent and the plain
least-squares standard error is too small. Three fits, each with a standard error:

- `all samples`: every sample after the warm-up against wall time; its standard error is
  Newey-West's (Bartlett weights, residuals correlated up to `hac_lag_s` of wall time), which
  covers the sawtooth; the plain one is given beside it.
- `per-minute minima`: the lowest RSS of each complete minute after the warm-up (the
  baseline between one episode's transient and the next), one point a minute, plain standard
  error with n - 2 degrees of freedom.
- `second half`: all samples of the second half of the fitted span, to see whether the
  growth slows down (an allocator filling its holes) or not (a leak).

The aim (a slope below `aim` MB/h) is `met` when the upper end of the 95 % interval of both
the all-samples and the minima fit is below it, `not met` when the lower end of either is
above it, and `not shown` otherwise: a 10-minute run rarely resolves a few MB per hour.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class SlopeFit:
    """slope [y per x unit] and its standard error `se` (the one to judge with); se_ols: the
    plain least-squares one; n points; dof: degrees of freedom for the t quantile."""

    slope: float
    se: float
    se_ols: float
    n: int
    dof: int

    def ci95(self) -> tuple[float, float]:
        if not (self.dof > 0 and math.isfinite(self.se)):
            return (float("nan"), float("nan"))
        half = float(stats.t.ppf(0.975, self.dof)) * self.se
        return (self.slope - half, self.slope + half)

    def text(self, unit: str, digits: int = 2) -> str:
        lo, hi = self.ci95()
        return (
            f"{self.slope:+.{digits}f} ± {self.se:.{digits}f} {unit} (SE; 95 % "
            f"[{lo:+.{digits}f}, {hi:+.{digits}f}], n {self.n})"
        )


NAN_FIT = SlopeFit(float("nan"), float("nan"), float("nan"), 0, 0)


def fit_slope(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> SlopeFit:
    """Least-squares slope of y on x with its plain standard error (nan-filled below 3 points
    or without spread in x)."""
    return fit_slope_hac(x, y, lag=0)


def fit_slope_hac(
    x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray, lag: int
) -> SlopeFit:
    """Least-squares slope of y on x; `se` is Newey-West's with Bartlett weights up to `lag`
    points apart (lag 0: the plain standard error), never below the plain one."""
    xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n = len(xa)
    if n < 3 or float(np.ptp(xa)) == 0.0:
        return NAN_FIT
    xc = xa - xa.mean()
    sxx = float(xc @ xc)
    slope = float(xc @ (ya - ya.mean())) / sxx
    resid = ya - ya.mean() - slope * xc
    se_ols = math.sqrt(float(resid @ resid) / (n - 2) / sxx)
    if lag <= 0:
        return SlopeFit(slope, se_ols, se_ols, n, n - 2)
    u = xc * resid  # score of each point
    s = float(u @ u)
    for k in range(1, min(lag, n - 1) + 1):
        s += 2.0 * (1.0 - k / (lag + 1.0)) * float(u[k:] @ u[:-k])
    se_hac = math.sqrt(max(s, 0.0) * n / (n - 2)) / sxx
    # Degrees of freedom: roughly one independent point per lag window.
    dof = max(1, int(n / (lag + 1)) - 2)
    return SlopeFit(slope, max(se_hac, se_ols), se_ols, n, dof)


def minute_minima(
    t_s: np.ndarray, y: np.ndarray, keep: np.ndarray, sample_every_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """(minute midpoints [h], lowest y) of each minute all of whose samples are kept and that
    has samples over at least 50 s of it (a partial last minute's minimum is biased high)."""
    minute = (t_s // 60.0).astype(int)
    xs, ys = [], []
    for m in np.unique(minute):
        sel = minute == m
        if not keep[sel].all():
            continue
        span = float(t_s[sel].max() - t_s[sel].min()) + sample_every_s
        if span < 50.0:
            continue
        xs.append((m + 0.5) / 60.0)
        ys.append(float(y[sel].min()))
    return np.array(xs), np.array(ys)


@dataclass(frozen=True)
class SlopeReport:
    """The fits of one run's RSS [MB] (slopes per hour) and per episode, and the verdict."""

    all_samples: SlopeFit
    minima: SlopeFit
    second_half: SlopeFit
    per_episode: SlopeFit  # MB per episode, all samples after the warm-up against the episode
    aim: float
    verdict: str  # "met", "not met", "not shown"
    why: str


def judge(all_samples: SlopeFit, minima: SlopeFit, aim: float) -> tuple[str, str]:
    (lo_a, hi_a), (lo_m, hi_m) = all_samples.ci95(), minima.ci95()
    if not all(math.isfinite(v) for v in (lo_a, hi_a, lo_m, hi_m)):
        return "not shown", "too few samples after the warm-up for an interval"
    if hi_a < aim and hi_m < aim:
        return "met", f"both 95 % intervals lie below {aim:g} MB/h"
    if lo_a > aim or lo_m > aim:
        return "not met", f"a 95 % interval lies above {aim:g} MB/h"
    return (
        "not shown",
        f"the 95 % intervals [{lo_a:+.1f}, {hi_a:+.1f}] (all samples) and [{lo_m:+.1f}, "
        f"{hi_m:+.1f}] (minima) MB/h do not both lie below {aim:g} MB/h: a longer run "
        f"would tell",
    )


def slope_report(
    t_s: np.ndarray,
    rss_mb: np.ndarray,
    episode: np.ndarray,
    keep: np.ndarray,
    sample_every_s: float,
    aim: float,
    hac_lag_s: float = 120.0,
) -> SlopeReport:
    """Fits over the samples where `keep` (after the warm-up)."""
    lag = max(1, round(hac_lag_s / sample_every_s))
    tk, yk, ek = t_s[keep], rss_mb[keep], episode[keep]
    all_fit = fit_slope_hac(tk / 3600.0, yk, lag)
    mx, my = minute_minima(t_s, rss_mb, keep, sample_every_s)
    min_fit = fit_slope(mx, my)
    if len(tk):
        half = tk >= (tk[0] + tk[-1]) / 2.0
        second = fit_slope_hac(tk[half] / 3600.0, yk[half], lag)
    else:
        second = NAN_FIT
    has_ep = ek > 0
    ep_fit = fit_slope_hac(ek[has_ep], yk[has_ep], lag)
    verdict, why = judge(all_fit, min_fit, aim)
    return SlopeReport(all_fit, min_fit, second, ep_fit, aim, verdict, why)
