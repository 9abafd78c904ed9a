"""Walking pattern: ZMP reference, the LIPM-consistent CP reference and the CoM reference.

ZMP reference (piecewise linear in time, continuous):
- standing: held at ``com0_xy`` (the CoM at start), then a ramp to the mid-point of the two
  initial feet during [t_stand - t_ramp, t_stand] (t_ramp = 1 s, shortened to t_stand if the
  standing time is shorter);
- step k: DSP-in from the mid-point of the previous and current support (step 0: of the two
  initial feet) to the support foot; held there during the SSP; DSP-out to the mid-point of
  the current and next support (after the last step: that mid-point, then held for good).

CP reference: the bounded solution of eq. 2, xi_dot = omega (xi - p), for that ZMP. On a
linear segment p(t) = p_b + v (t - t_b), t in [t_a, t_b]::

    xi(t) = p(t) + v / omega + e^{omega (t - t_b)} (xi(t_b) - p_b - v / omega)

which satisfies eq. 2 exactly; the recursion runs backward from the end of the schedule,
where xi = the final ZMP. A schedule that keeps going (``VelocityPlanner``) ends at its last
planned step, followed by standing. For speed the recursion starts at most ``tail_s`` (default
40 / omega) after the last sample: that truncation changes the CP by at most
e^{-40} * (ZMP step) ~ 1e-18 m, i.e. nothing in double precision.

Why this pattern generator. The authors used a Herdt/Wieber CoM-jerk MPC (horizon 2.5 s,
ZMP box around this same ZMP reference) and took CP = c + c_dot/omega from its prediction.
A closed-form CP over the piecewise-linear ZMP reference is an honest substitute here: it is
exactly consistent with the LIPM the CP-MPC predicts with (eq. 2, no discretisation or
tracking error of its own), it costs tens of microseconds instead of a QP, and because it is
a stateless function of the schedule it is re-planned every tick when the stepping
controller or the DSP scaler changes step times or landings. What it gives up: the Herdt
MPC's smoothing (its CoM jerk is bounded, our reference CP has kinks at the ZMP knots) and
the 1 cm inward y offset the authors used in their pattern generator only.
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import numpy as np
from numba.extending import register_jitable

from controller.footsteps import StepSchedule, plan_in_place
from controller.jit import compiled, on_warm_up

T_RAMP_S = 1.0  # standing: the ZMP moves from the CoM to the feet's mid-point in the last 1 s
TAIL_OMEGA_T = 40.0  # e^{-40} ~ 4e-18: recursion start after the last sample, in units of 1/omega
_CHUNK_OMEGA_T = 300.0  # keep e^{+-omega dt} within float range in the vectorised sums


class ZmpKnots(NamedTuple):
    """Knots of the piecewise-linear ZMP reference (xy packed as complex x + iy: one 1-D
    array per quantity keeps the hot path at a few cheap numpy calls).

    t_s (m,) strictly increasing [s]; zmp (m,) complex [m]; before t_s[0] and after t_s[-1]
    the ZMP is held. Segment s is [t_{s-1}, t_s) (s = 0: before the first knot, s = m: after
    the last); seg_step (m+1,) int and seg_ssp (m+1,) bool give its step index (-1 standing,
    n_steps done) and whether it is an SSP. k_lo..k_hi: the steps covered. complete: the
    last knot is the end of the schedule (False: truncated after the requested window).
    """

    t_s: np.ndarray
    zmp: np.ndarray
    seg_step: np.ndarray
    seg_ssp: np.ndarray
    k_lo: int
    k_hi: int
    complete: bool

    @property
    def zmp_xy(self) -> np.ndarray:
        """(m, 2) knot values [m]."""
        return _xy(self.zmp)


class PatternSamples(NamedTuple):
    """References sampled at t_s[j] = t0 + j ts, j = 0..n.

    t_s (n+1,) [s]; zmp_ref_xy, cp_ref_xy (n+1, 2) [m]; cp_ref_vel_xy (n+1, 2) [m/s]
    (= omega (xi - p), eq. 2); step_index (n+1,) int: the step containing the sample, -1
    while standing before step 0, n_steps after the last step; in_ssp (n+1,) bool;
    com_ref_xy (n+1, 2) [m] or None: the LIPM CoM (c_dot = omega (xi - c)) from the CoM
    given at t0, in closed form (only when ``com_t0_xy`` is passed).
    """

    t_s: np.ndarray
    zmp_ref_xy: np.ndarray
    cp_ref_xy: np.ndarray
    cp_ref_vel_xy: np.ndarray
    step_index: np.ndarray
    in_ssp: np.ndarray
    com_ref_xy: np.ndarray | None = None


def _xy(z: np.ndarray) -> np.ndarray:
    """complex (N,) -> float (N, 2) view (x, y) without copying."""
    return np.ascontiguousarray(z).view(np.float64).reshape(-1, 2)


def _check_omega(omega: float) -> float:
    if not (math.isfinite(omega) and omega > 0.0):
        raise ValueError(f"omega={omega!r} 1/s is not allowed: need a finite value > 0")
    return float(omega)


def zmp_knots(
    schedule: StepSchedule,
    com0_xy: Any,
    t_from_s: float = -math.inf,
    t_to_s: float = math.inf,
    *,
    t_ramp_s: float = T_RAMP_S,
) -> ZmpKnots:
    """Knots of the ZMP reference covering [t_from_s, t_to_s] [s] (default: all of it).

    Layout: if k_lo = 0, first the ramp start (value com0_xy); then the start of step k_lo
    and, for each covered step, its SSP start, SSP end and end.
    """
    if not (math.isfinite(t_ramp_s) and t_ramp_s > 0.0):
        raise ValueError(f"t_ramp_s={t_ramp_s!r} s is not allowed: need a finite value > 0")
    n = schedule.n_steps
    steps = schedule.steps
    k_lo = min(max(schedule.locate(t_from_s).k, 0), n - 1) if t_from_s > -math.inf else 0
    k_hi = min(max(schedule.locate(t_to_s).k, 0), n - 1) if t_to_s < math.inf else n - 1
    starts = schedule.starts_s(k_lo, k_hi)
    ts: list[float] = []
    zs: list[complex] = []
    seg_step = [k_lo - 1]  # before the first knot (never sampled unless k_lo = 0)
    seg_ssp = [False]
    if k_lo == 0:
        t_stand = schedule.t_stand_s
        c0 = np.asarray(com0_xy, dtype=float)
        if c0.shape != (2,) or not np.all(np.isfinite(c0)):
            raise ValueError(f"com0_xy={com0_xy!r} is not allowed: need 2 finite numbers in m")
        ts.append(t_stand - min(t_ramp_s, t_stand))
        zs.append(complex(c0[0], c0[1]))
        seg_step.append(-1)  # the ramp
        seg_ssp.append(False)
        prev = complex(*schedule.initial_feet.xy(steps[0].swing))
    else:
        prev = complex(*steps[k_lo - 1].support_xy)
    cur = complex(*steps[k_lo].support_xy)
    ts.append(starts[0])
    zs.append((prev + cur) / 2.0)
    final = complex(*schedule.final_xy)
    for i, k in enumerate(range(k_lo, k_hi + 1)):
        st = steps[k]
        nxt = complex(*steps[k + 1].support_xy) if k + 1 < n else final
        # Same sums as StepSchedule.t_ssp_start_s / t_ssp_end_s, so phases agree bit for bit.
        t_ssp0 = starts[i] + st.t_dsp_in_s
        ts += (t_ssp0, t_ssp0 + st.t_ssp_s, starts[i + 1])
        zs += (cur, cur, (cur + nxt) / 2.0)
        seg_step += (k, k, k)
        seg_ssp += (False, True, False)
        cur = nxt
    seg_step.append(k_hi + 1)
    seg_ssp.append(False)
    return ZmpKnots(
        np.array(ts),
        np.array(zs),
        np.array(seg_step),
        np.array(seg_ssp),
        k_lo,
        k_hi,
        k_hi == n - 1,
    )


def _slopes(knots: ZmpKnots) -> np.ndarray:
    """(m+1,) complex ZMP slope [m/s] of each segment; 0 before the first and after the last
    knot (the ZMP is held there)."""
    t, z = knots.t_s, knots.zmp
    m = len(t)
    v = np.zeros(m + 1, dtype=complex)
    v[1:m] = (z[1:] - z[:-1]) / (t[1:] - t[:-1])
    return v


def cp_at_knots(knots: ZmpKnots, omega: float, slopes: np.ndarray | None = None) -> np.ndarray:
    """CP reference at each knot, (m,) complex [m].

    The bounded solution of eq. 2, xi(t) = omega int_t^inf e^{-omega (s - t)} p(s) ds,
    integrated by parts over the piecewise-linear p:
    xi(t_i) = p_i + v_i / omega + sum_{j > i} e^{-omega (t_j - t_i)} (v_j - v_{j-1}) / omega,
    v_i the slope after knot i (0 after the last knot: the ZMP is held, xi_end = p_end).
    The suffix sums are taken with weights e^{-omega (t_j - t_0)} per chunk of at most
    300 / omega seconds, so nothing over- or underflows on any horizon.
    """
    omega = _check_omega(omega)
    t, z = knots.t_s, knots.zmp
    v = _slopes(knots) if slopes is None else slopes
    dv = v[2:] - v[1:-1]  # (m-1,): slope change at knots 1..m-1
    tail = np.zeros(len(t), dtype=complex)  # sum_{j > i} e^{-omega (t_j - t_i)} dv_j
    end = len(t) - 1
    while end > 0:
        start = 0
        if omega * (t[end] - t[0]) > _CHUNK_OMEGA_T:  # rare: very long windows only
            start = int(np.searchsorted(t, t[end] - _CHUNK_OMEGA_T / omega, side="left"))
            start = min(start, end - 1)
        w = np.exp((t[start : end + 1] - t[start]) * -omega)  # knots start..end
        suffix = np.cumsum((w[1:] * dv[start:end])[::-1])[::-1]  # far (small) terms first
        # Knots start..end-1 see the chunk's later knots, plus what lies beyond `end`.
        tail[start:end] = (suffix + w[-1] * tail[end]) / w[:-1]
        end = start
    return z + (v[1:] + tail) / omega


def _evaluate(
    knots: ZmpKnots, xi_knots: np.ndarray, slopes: np.ndarray, t: np.ndarray, omega: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZMP and CP reference (N,) complex [m] at times t (N,), and each sample's segment."""
    tk, zk = knots.t_s, knots.zmp
    seg = tk.searchsorted(t, side="right")  # segment [t_{seg-1}, t_seg)
    nk = np.minimum(seg, len(tk) - 1)  # the knot that ends the segment (or the last knot)
    vo = slopes[seg] / omega
    dt = np.minimum(t - tk[nk], 0.0)  # <= 0: the exponent never overflows
    z_n = zk[nk]
    zmp = z_n + (omega * dt) * vo
    cp = zmp + vo + np.exp(omega * dt) * (xi_knots[nk] - z_n - vo)
    return zmp, cp, seg


def _com_closed_form(
    knots: ZmpKnots,
    slopes: np.ndarray,
    t: np.ndarray,
    seg: np.ndarray,
    zmp: np.ndarray,
    cp: np.ndarray,
    com_t0: complex,
    omega: float,
) -> np.ndarray:
    """LIPM CoM (N,) complex [m] at times t from c(t[0]) = com_t0, exact for the knots.

    The stable component eta = 2 c - xi obeys eta_dot = -omega (eta - p); by parts,
    eta(t) = p - v/omega + e^{-omega (t - t0)} (eta_0 - p_0 + v_0/omega)
             + sum_{t0 < t_j <= t} e^{-omega (t - t_j)} (v_j - v_{j-1}) / omega,
    and c = (xi + eta) / 2. All exponents are <= 0.
    """
    tk = knots.t_s
    lo, hi = tk.searchsorted((t[0], t[-1]), side="right")
    vo = slopes[seg] / omega
    d0 = t - t[0]
    eta = zmp - vo + np.exp(-omega * d0) * (2.0 * com_t0 - cp[0] - zmp[0] + vo[0])
    if hi > lo:  # knots inside (t0, t_last]
        dv = slopes[lo + 1 : hi + 1] - slopes[lo:hi]
        d = t[:, None] - tk[None, lo:hi]
        e = np.exp(-omega * d, where=d >= 0.0, out=np.zeros_like(d))
        eta = eta + (e @ dv) / omega
    return (cp + eta) / 2.0


def sample_references(
    schedule: StepSchedule,
    t0_s: float,
    n: int,
    ts_s: float,
    omega: float,
    com0_xy: Any,
    *,
    t_ramp_s: float = T_RAMP_S,
    tail_s: float | None = None,
    com_t0_xy: Any | None = None,
) -> PatternSamples:
    """ZMP and CP references at t0 + j ts, j = 0..n (see module docstring).

    Args:
        schedule: the current step schedule (read only).
        t0_s: first sample time [s]; n: number of intervals (n + 1 samples); ts_s: sample
            period [s] (> 0); omega: LIPM natural frequency [1/s]; com0_xy: CoM xy at start
            [m] (where the standing ZMP starts). tail_s: how far after the last sample the CP
            recursion starts [s], default 40 / omega. com_t0_xy: CoM xy at t0 [m]; when
            given, ``com_ref_xy`` holds the LIPM CoM from there (exact, closed form).
    """
    omega = _check_omega(omega)
    if int(n) != n or n < 0:
        raise ValueError(f"n={n!r} is not allowed: need an integer >= 0")
    if not (math.isfinite(ts_s) and ts_s > 0.0):
        raise ValueError(f"ts_s={ts_s!r} s is not allowed: need a finite value > 0")
    if not math.isfinite(t0_s):
        raise ValueError(f"t0_s={t0_s!r} is not allowed: need a finite time in s")
    tail = TAIL_OMEGA_T / omega if tail_s is None else float(tail_s)
    t = np.arange(int(n) + 1) * ts_s + t0_s
    t_last = t0_s + ts_s * int(n)
    knots = zmp_knots(schedule, com0_xy, t0_s, t_last + tail, t_ramp_s=t_ramp_s)
    tk = knots.t_s
    if com_t0_xy is None and omega * (tk[-1] - tk[0]) <= _CHUNK_OMEGA_T:
        return _sampled_compiled(knots, t, omega)  # the MPC's every call
    return sampled_reference(knots, t, omega, com_t0_xy)


def sampled_reference(
    knots: ZmpKnots, t: np.ndarray, omega: float, com_t0_xy: Any | None = None
) -> PatternSamples:
    """`sample_references` from its ``knots`` at times ``t``, in numpy on complex xy: any
    span of knots, and the CoM (``com_t0_xy``); the reference of `_sampled_compiled`."""
    slopes = _slopes(knots)
    zmp, cp, seg = _evaluate(knots, cp_at_knots(knots, omega, slopes), slopes, t, omega)
    com = None
    if com_t0_xy is not None:
        c0 = np.asarray(com_t0_xy, dtype=float)
        if c0.shape != (2,) or not np.all(np.isfinite(c0)):
            raise ValueError(f"com_t0_xy={com_t0_xy!r} is not allowed: need 2 finite numbers")
        c0c = complex(c0[0], c0[1])
        com = _xy(_com_closed_form(knots, slopes, t, seg, zmp, cp, c0c, omega))
    return PatternSamples(
        t,
        _xy(zmp),
        _xy(cp),
        _xy((cp - zmp) * omega),
        knots.seg_step[seg],
        knots.seg_ssp[seg],
        com,
    )


def _sampled_compiled(knots: ZmpKnots, t: np.ndarray, omega: float) -> PatternSamples:
    """`sample_references` without the CoM, for knots spanning at most 300 / omega (one chunk
    of `cp_at_knots`): the same IEEE operations in the same order in one compiled kernel,
    around numpy's two exp calls (numba's exp differs from numpy's in the last bit now and
    then, so numpy keeps them). ~30 numpy calls on short arrays in the reference, run once
    per MPC solve and so always cold (~115 µs a solve in the 2 kHz loop). Equal to the
    reference bit for bit (tests/test_pattern.py)."""
    tk, zk = knots.t_s, _xy(knots.zmp)
    m, ns = len(tk), len(t)
    w = np.exp((tk - tk[0]) * -omega)  # cp_at_knots' weights (start = 0)
    zmp, cp, vel = np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2))
    step_index = np.empty(ns, dtype=knots.seg_step.dtype)
    in_ssp = np.empty(ns, dtype=np.bool_)
    work = np.empty((2 * m + 1, 2))  # the slopes, the CP at the knots
    seg, omega_dt = np.empty(ns, dtype=np.int64), np.empty(ns)
    references_at_knots_compiled(tk, zk, w, t, omega, work, seg, omega_dt)
    # numpy's exp on a contiguous array, as `_evaluate` takes it (a strided one may take
    # another loop)
    e = np.exp(omega_dt)
    references_sampled_compiled(
        tk,
        zk,
        work,
        seg,
        omega_dt,
        e,
        omega,
        knots.seg_step,
        knots.seg_ssp,
        zmp,
        cp,
        vel,
        step_index,
        in_ssp,
    )
    return PatternSamples(t, zmp, cp, vel, step_index, in_ssp, None)


@register_jitable  # a Python function the kernels below may call
def _div_real(ar: float, ai: float, c: float) -> tuple[float, float]:
    """(ar + i ai) / c as numpy divides a complex by a real (made complex): Smith's formula
    with a zero imaginary part, so a multiply by 1 / c, not a division."""
    rat = 0.0 / c
    scl = 1.0 / (c + 0.0 * rat)
    return (ar + ai * rat) * scl, (ai - ar * rat) * scl


def references_at_knots(
    tk: np.ndarray,
    zk: np.ndarray,
    w: np.ndarray,
    t: np.ndarray,
    omega: float,
    work: np.ndarray,
    seg: np.ndarray,
    omega_dt: np.ndarray,
) -> None:
    """`_slopes`, one chunk of `cp_at_knots` and `_evaluate`'s segments in plain floats
    (complex x + iy as pairs): into ``work`` rows [0, m]: the slopes, [m+1, 2m]: the CP at
    the knots; ``seg``: each sample's segment, ``omega_dt`` its exponent (<= 0). ``w``:
    e^{-omega (t_k - t_0)} (numpy's exp). The reference of
    :data:`references_at_knots_compiled`."""
    m = tk.shape[0]
    v = work[: m + 1]
    v[0, 0] = v[0, 1] = v[m, 0] = v[m, 1] = 0.0
    for i in range(1, m):
        v[i, 0], v[i, 1] = _div_real(
            zk[i, 0] - zk[i - 1, 0], zk[i, 1] - zk[i - 1, 1], tk[i] - tk[i - 1]
        )
    xi = work[m + 1 : 2 * m + 1]
    # tail_i = sum_{j > i} w_j dv_j / w_i, the suffix sum from the far end (cumsum's order)
    xi[m - 1, 0] = xi[m - 1, 1] = 0.0  # tail[m - 1]
    if m >= 2:
        # (suffix + w[-1] * tail[end]) with tail[end] = 0: numpy's complex product is 0 + 0i
        zr = w[m - 1] * 0.0 - 0.0 * 0.0
        zi = w[m - 1] * 0.0 + 0.0 * 0.0
        sr = si = 0.0
        for j in range(m - 2, -1, -1):  # dv_j = v[j + 2] - v[j + 1], weighted by w[j + 1]
            # numpy's complex product with w + 0i
            dr, di = v[j + 2, 0] - v[j + 1, 0], v[j + 2, 1] - v[j + 1, 1]
            pr, pi = w[j + 1] * dr - 0.0 * di, w[j + 1] * di + 0.0 * dr
            if j == m - 2:
                sr, si = pr, pi
            else:
                sr, si = sr + pr, si + pi
            xi[j, 0], xi[j, 1] = _div_real(sr + zr, si + zi, w[j])
    for i in range(m):  # xi = z + (v[1:] + tail) / omega
        qr, qi = _div_real(v[i + 1, 0] + xi[i, 0], v[i + 1, 1] + xi[i, 1], omega)
        xi[i, 0], xi[i, 1] = zk[i, 0] + qr, zk[i, 1] + qi
    for s in range(t.shape[0]):
        # tk.searchsorted(t, side="right"): the first knot after t
        lo, hi = 0, m
        while lo < hi:
            mid = (lo + hi) // 2
            if t[s] < tk[mid]:
                hi = mid
            else:
                lo = mid + 1
        seg[s] = lo
        nk = min(lo, m - 1)
        omega_dt[s] = omega * min(t[s] - tk[nk], 0.0)


def references_sampled(
    tk: np.ndarray,
    zk: np.ndarray,
    work: np.ndarray,
    seg: np.ndarray,
    omega_dt: np.ndarray,
    e: np.ndarray,
    omega: float,
    seg_step: np.ndarray,
    seg_ssp: np.ndarray,
    zmp: np.ndarray,
    cp: np.ndarray,
    vel: np.ndarray,
    step_index: np.ndarray,
    in_ssp: np.ndarray,
) -> None:
    """The rest of `_evaluate` and `sample_references` from :func:`references_at_knots`'
    ``work``, ``seg`` and ``omega_dt``, ``e`` = numpy's exp of the last: the ZMP and CP references
    (ns, 2), the CP's velocity, each sample's step and phase. The reference of
    :data:`references_sampled_compiled`."""
    m = tk.shape[0]
    for s in range(seg.shape[0]):
        g = seg[s]
        nk = min(g, m - 1)
        vr, vi = _div_real(work[g, 0], work[g, 1], omega)
        a, ea = omega_dt[s], e[s]  # real factors: numpy's complex products with a + 0i
        pr, pi = zk[nk, 0] + (a * vr - 0.0 * vi), zk[nk, 1] + (a * vi + 0.0 * vr)
        dr = work[m + 1 + nk, 0] - zk[nk, 0] - vr
        di = work[m + 1 + nk, 1] - zk[nk, 1] - vi
        cr, ci = pr + vr + (ea * dr - 0.0 * di), pi + vi + (ea * di + 0.0 * dr)
        zmp[s, 0], zmp[s, 1] = pr, pi
        cp[s, 0], cp[s, 1] = cr, ci
        # (cp - zmp) * omega, numpy's complex product with omega + 0i
        ur, ui = cr - pr, ci - pi
        vel[s, 0], vel[s, 1] = ur * omega - ui * 0.0, ur * 0.0 + ui * omega
        step_index[s] = seg_step[g]
        in_ssp[s] = seg_ssp[g]


references_at_knots_compiled = compiled(references_at_knots)
references_sampled_compiled = compiled(references_sampled)


@on_warm_up
def _warm_up() -> None:
    sample_references(plan_in_place(), 3.0, 4, 0.02, 3.6, (0.0, 0.0))


def reference_at(
    schedule: StepSchedule,
    t_s: float,
    omega: float,
    com0_xy: Any,
    *,
    t_ramp_s: float = T_RAMP_S,
) -> tuple[np.ndarray, np.ndarray]:
    """(ZMP reference (2,), CP reference (2,)) [m] at one time ``t_s``."""
    s = sample_references(schedule, t_s, 0, 1.0, omega, com0_xy, t_ramp_s=t_ramp_s)
    return s.zmp_ref_xy[0].copy(), s.cp_ref_xy[0].copy()


def com_from_cp(cp_xy: Any, com_t0_xy: Any, ts_s: float, omega: float) -> np.ndarray:
    """CoM (n+1, 2) [m] of the LIPM, c_dot = omega (xi - c), integrated forward from
    ``com_t0_xy`` (2,) at the first sample, for any sampled CP ``cp_xy`` (n+1, 2) spaced
    ``ts_s`` (e.g. the CP-MPC's prediction).

    Exact for a CP that is linear between samples:
    c_{j+1} = a c_j + (q - a) xi_j + (1 - q) xi_{j+1}, a = e^{-omega ts},
    q = (1 - a) / (omega ts). The reference CP is exponential between samples, so for it the
    error is ~4e-5 m at 20 ms; for the reference itself use ``sample_references(...,
    com_t0_xy=...)``, which is exact. An initial CoM error decays at rate omega.
    """
    omega = _check_omega(omega)
    if not (math.isfinite(ts_s) and ts_s > 0.0):
        raise ValueError(f"ts_s={ts_s!r} s is not allowed: need a finite value > 0")
    xi = np.asarray(cp_xy, dtype=float)
    c0 = np.asarray(com_t0_xy, dtype=float)
    if xi.ndim != 2 or xi.shape[1] != 2 or len(xi) < 1:
        raise ValueError(f"cp_xy has shape {xi.shape}: need (n+1, 2) with n >= 0")
    if c0.shape != (2,):
        raise ValueError(f"com_t0_xy has shape {c0.shape}: need (2,)")
    a = math.exp(-omega * ts_s)
    q = -math.expm1(-omega * ts_s) / (omega * ts_s)
    return _first_order(a, (q - a) * xi[:-1] + (1.0 - q) * xi[1:], c0)


def _first_order(a: float, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """x_{j+1} = a x_j + u_j from x0 (2,), u (n, 2) -> x (n+1, 2), vectorised.

    x_{j0+i} = a^i (x_{j0} + sum_{l<i} a^{-(l+1)} u_{j0+l}) per chunk short enough that
    a^{-i} stays far from overflow; the rounding error stays relative to |x|, not a^{-i}.
    """
    x = np.empty((len(u) + 1, 2))
    x[0] = x0
    chunk = max(1, int(_CHUNK_OMEGA_T / -math.log(a))) if a < 1.0 else len(u) + 1
    j0 = 0
    while j0 < len(u):
        uj = u[j0 : j0 + chunk]
        powers = a ** np.arange(1, len(uj) + 1)
        x[j0 + 1 : j0 + 1 + len(uj)] = powers[:, None] * (
            x[j0] + np.cumsum(uj / powers[:, None], axis=0)
        )
        j0 += len(uj)
    return x


def benchmark(
    n_calls: int = 500,
    n: int = 75,
    ts_s: float = 0.02,
    omega: float = math.sqrt(9.81 / 0.73),
    schedule: StepSchedule | None = None,
) -> float:
    """Median wall time of one ``sample_references`` call [us], over t0 spread across the walk.

    Default: the paper's in-place schedule, N = 75 samples of 20 ms, omega for z_c = 0.73 m.
    """
    sched = plan_in_place() if schedule is None else schedule
    t_span = sched.t_walk_end_s
    durations = []
    for i in range(int(n_calls)):
        t0 = t_span * i / max(int(n_calls), 1)
        tic = time.perf_counter()
        sample_references(sched, t0, n, ts_s, omega, (0.0, 0.0))
        durations.append(time.perf_counter() - tic)
    return float(np.median(durations) * 1e6)
