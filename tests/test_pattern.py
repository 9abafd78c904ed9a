"""Pattern generator: ZMP reference values, CP reference exactness (eq. 2), re-planning, speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller import pattern
from controller.footsteps import VelocityPlanner, plan_in_place
from controller.pattern import (
    TAIL_OMEGA_T,
    benchmark,
    com_from_cp,
    reference_at,
    sample_references,
    sampled_reference,
    zmp_knots,
)

OMEGA = math.sqrt(9.81 / 0.73)
COM0 = (0.02, -0.01)


def _rk4_cp(schedule, t_a: float, duration_s: float, h: float = 1e-4) -> tuple:  # type: ignore[no-untyped-def]
    """Integrate eq. 2 forward with RK4 from the reference CP at t_a; ZMP from the pattern at
    every RK4 stage time. Returns (times, integrated CP, reference CP), complex."""
    k = round(duration_s / h)
    ref = sample_references(schedule, t_a, 2 * k, h / 2.0, OMEGA, COM0)
    p = (ref.zmp_ref_xy[:, 0] + 1j * ref.zmp_ref_xy[:, 1]).tolist()
    xi_ref = ref.cp_ref_xy[::2, 0] + 1j * ref.cp_ref_xy[::2, 1]
    xi = complex(xi_ref[0])
    out = [xi]
    w = OMEGA
    for j in range(k):
        p0, pm, p1 = p[2 * j], p[2 * j + 1], p[2 * j + 2]
        k1 = w * (xi - p0)
        k2 = w * (xi + 0.5 * h * k1 - pm)
        k3 = w * (xi + 0.5 * h * k2 - pm)
        k4 = w * (xi + h * k3 - p1)
        xi += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(xi)
    return ref.t_s[::2], np.array(out), xi_ref


def test_zmp_reference_values_at_phase_boundaries() -> None:
    s = plan_in_place()

    def zmp(t: float) -> np.ndarray:
        return reference_at(s, t, OMEGA, COM0)[0]

    np.testing.assert_allclose(zmp(0.0), COM0, atol=1e-15)
    np.testing.assert_allclose(zmp(1.0), COM0, atol=1e-15)  # ramp starts at t_stand - 1 s
    np.testing.assert_allclose(zmp(1.5), np.multiply(COM0, 0.5), atol=1e-15)
    np.testing.assert_allclose(zmp(2.0), (0.0, 0.0), atol=1e-15)  # mid-point of initial feet
    np.testing.assert_allclose(zmp(2.075), (0.0, 0.1025 / 2), atol=1e-12)  # DSP-in half way
    for k in range(14):
        sup = s.step(k).support_xy
        np.testing.assert_allclose(zmp(s.t_ssp_start_s(k)), sup, atol=1e-12)
        np.testing.assert_allclose(zmp(s.t_ssp_end_s(k) - 1e-9), sup, atol=1e-12)
        mid = np.add(sup, s.landing_xy(k)) / 2.0
        np.testing.assert_allclose(zmp(s.t_end_s(k)), mid, atol=1e-12)
    assert zmp(2.9)[1] == pytest.approx((0.1025 - 0.1125) / 2.0, abs=1e-12)
    np.testing.assert_allclose(zmp(30.0), (0.0, 0.0), atol=1e-15)  # final mid-point, held


def test_zmp_reference_is_continuous() -> None:
    s = plan_in_place()
    ref = sample_references(s, 0.0, 16000, 1e-3, OMEGA, COM0)
    jumps = np.abs(np.diff(ref.zmp_ref_xy, axis=0)).max(axis=0)
    # Fastest ramp: 0.1225 m over a 0.15 s half DSP -> 0.82 mm per ms; no jumps anywhere.
    assert jumps.max() < 0.83e-3
    cp_jumps = np.abs(np.diff(ref.cp_ref_xy, axis=0)).max()
    assert cp_jumps < 1.5e-3


def test_cp_reference_satisfies_eq2_numerically() -> None:
    s = plan_in_place()
    worst = 0.0
    for t_a in np.arange(0.0, 16.0, 0.8):  # short windows: forward integration diverges
        _, xi_int, xi_ref = _rk4_cp(s, float(t_a), 0.8)
        worst = max(worst, float(np.abs(xi_int - xi_ref).max()))
    assert worst < 1e-6
    assert worst > 0.0


def test_cp_reference_satisfies_eq2_after_online_edits() -> None:
    s = plan_in_place()
    s.set_current_ssp(4, 0.5234)  # knots off the RK4 grid
    s.set_landing(4, (-0.07, -0.16))
    s.set_next_dsp(4, 0.1432)
    _, xi_int, xi_ref = _rk4_cp(s, 5.9, 1.2)
    assert np.abs(xi_int - xi_ref).max() < 1e-6


def test_cp_reference_ends_at_final_zmp() -> None:
    s = plan_in_place()
    end = s.t_walk_end_s
    z, xi = reference_at(s, end, OMEGA, COM0)
    np.testing.assert_allclose(xi, (0.0, 0.0), atol=1e-15)
    np.testing.assert_allclose(z, (0.0, 0.0), atol=1e-15)
    # Just before the end the CP leads the ZMP toward the final mid-point.
    z1, xi1 = reference_at(s, end - 0.1, OMEGA, COM0)
    assert abs(xi1[1]) < abs(z1[1])


def test_truncated_tail_matches_full_recursion() -> None:
    s = plan_in_place(n_steps=40)
    short = sample_references(s, 6.0, 75, 0.02, OMEGA, COM0)
    full = sample_references(s, 6.0, 75, 0.02, OMEGA, COM0, tail_s=1e3)
    assert zmp_knots(s, COM0, 6.0, 7.5 + 40 / OMEGA).complete is False
    np.testing.assert_allclose(short.cp_ref_xy, full.cp_ref_xy, rtol=0, atol=1e-15)


def test_step_index_and_ssp_flags_match_schedule() -> None:
    s = plan_in_place()
    s.set_current_ssp(3, 0.55)
    ref = sample_references(s, 0.0, 3300, 0.005, OMEGA, COM0)
    for t, k, ssp in zip(ref.t_s, ref.step_index, ref.in_ssp, strict=True):
        ph = s.locate(float(t))
        assert k == ph.k
        assert ssp == (ph.name == "ssp")
    assert ref.step_index[0] == -1 and ref.step_index[-1] == 14


def test_changing_current_ssp_shifts_the_future_exactly() -> None:
    s = plan_in_place()
    old = sample_references(s, 5.9, 75, 0.02, OMEGA, COM0)
    s.set_current_ssp(4, 0.5)  # SSP of step 4 now ends at 6.25 instead of 6.35
    new = sample_references(s, 5.9, 75, 0.02, OMEGA, COM0)
    later = new.t_s >= 6.25 - 1e-9
    assert later.sum() > 50
    # After the shortened SSP the pattern is the old one 0.1 s (5 samples) later in time.
    idx = np.nonzero(later)[0]
    idx = idx[idx + 5 < len(old.t_s)]
    np.testing.assert_allclose(new.zmp_ref_xy[idx], old.zmp_ref_xy[idx + 5], atol=1e-12)
    np.testing.assert_allclose(new.cp_ref_xy[idx], old.cp_ref_xy[idx + 5], atol=1e-12)
    assert new.in_ssp[new.t_s < 6.25 - 1e-9].all()
    # During the SSP the ZMP stays on the support foot, but the CP moves toward it sooner.
    np.testing.assert_allclose(new.zmp_ref_xy[~later], old.zmp_ref_xy[~later], atol=1e-15)
    assert np.abs(new.cp_ref_xy[0] - old.cp_ref_xy[0]).max() > 1e-3


def test_moving_the_landing_changes_only_the_future() -> None:
    s = plan_in_place()
    old = sample_references(s, 5.9, 75, 0.02, OMEGA, COM0)
    s.set_landing(4, (-0.1, -0.1225))
    new = sample_references(s, 5.9, 75, 0.02, OMEGA, COM0)
    ssp = new.t_s < 6.35 - 1e-9
    np.testing.assert_allclose(new.zmp_ref_xy[ssp], old.zmp_ref_xy[ssp], atol=1e-15)
    assert new.cp_ref_xy[0, 0] < old.cp_ref_xy[0, 0] - 1e-3  # CP already heads backward
    np.testing.assert_allclose(new.zmp_ref_xy[55], (-0.1, -0.1225), atol=1e-12)  # 7.0 s: SSP 5


def test_velocity_planner_schedule_gives_consistent_references() -> None:
    p = VelocityPlanner()
    p.set_command(0.2, 0.0, 0.0)
    sched = p.update(6.0)
    ref = sample_references(sched, 6.0, 75, 0.02, OMEGA, COM0)
    assert np.all(np.diff(ref.zmp_ref_xy[:, 0]) >= -1e-12)  # walking forward
    _, xi_int, xi_ref = _rk4_cp(sched, 6.0, 1.0)
    assert np.abs(xi_int - xi_ref).max() < 1e-6


def test_cp_velocity_is_eq2() -> None:
    s = plan_in_place()
    ref = sample_references(s, 4.0, 75, 0.02, OMEGA, COM0)
    fd = (
        sample_references(s, 4.0 + 1e-6, 75, 0.02, OMEGA, COM0).cp_ref_xy
        - sample_references(s, 4.0 - 1e-6, 75, 0.02, OMEGA, COM0).cp_ref_xy
    ) / 2e-6
    np.testing.assert_allclose(ref.cp_ref_vel_xy, fd, atol=1e-6)


def test_com_from_cp_matches_rk4_lipm() -> None:
    s = plan_in_place()
    ts, n = 0.02, 75
    ref = sample_references(s, 5.0, n, ts, OMEGA, COM0)
    c0 = ref.cp_ref_xy[0] + np.array([0.01, -0.02])  # start off the reference on purpose
    com = com_from_cp(ref.cp_ref_xy, c0, ts, OMEGA)
    # RK4 of c_dot = omega (xi - c) with the exact CP at 0.1 ms.
    h = 1e-4
    fine = sample_references(s, 5.0, 2 * round(n * ts / h), h / 2, OMEGA, COM0).cp_ref_xy
    c = c0.copy()
    c_fine = [c.copy()]
    for j in range(round(n * ts / h)):
        x0, xm, x1 = fine[2 * j], fine[2 * j + 1], fine[2 * j + 2]
        k1 = OMEGA * (x0 - c)
        k2 = OMEGA * (xm - c - 0.5 * h * k1)
        k3 = OMEGA * (xm - c - 0.5 * h * k2)
        k4 = OMEGA * (x1 - c - h * k3)
        c = c + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        c_fine.append(c.copy())
    c_rk4 = np.array(c_fine)[:: round(ts / h)]
    err = np.abs(com - c_rk4).max()
    assert 1e-6 < err < 5e-5  # the CP is exponential, not linear, between 20 ms samples
    # The closed form of sample_references is exact.
    exact = sample_references(s, 5.0, n, ts, OMEGA, COM0, com_t0_xy=c0).com_ref_xy
    assert exact is not None
    assert np.abs(exact - c_rk4).max() < 1e-10
    # For a CP that *is* linear between samples the formula is exact.
    xi_lin = np.column_stack((np.linspace(0.0, 0.1, 11), np.zeros(11)))
    c_lin = com_from_cp(xi_lin, (0.0, 0.0), 0.1, OMEGA)
    r = 0.1 / 1.0  # CP speed [m/s]; exact solution c = r t - r/omega (1 - e^{-omega t})
    t = np.arange(11) * 0.1
    np.testing.assert_allclose(
        c_lin[:, 0], r * t - r / OMEGA * (1 - np.exp(-OMEGA * t)), atol=1e-15
    )


def test_com_from_cp_long_horizon_is_finite() -> None:
    xi = np.tile([0.1, 0.0], (20001, 1))
    c = com_from_cp(xi, (0.0, 0.0), 0.02, OMEGA)  # omega * T = 1464: chunked, no overflow
    assert np.all(np.isfinite(c))
    assert c[-1, 0] == pytest.approx(0.1, abs=1e-12)


def test_reference_at_equals_sampled() -> None:
    s = plan_in_place()
    ref = sample_references(s, 5.0, 75, 0.02, OMEGA, COM0)
    z, xi = reference_at(s, float(ref.t_s[33]), OMEGA, COM0)
    np.testing.assert_allclose(z, ref.zmp_ref_xy[33], atol=1e-15)
    np.testing.assert_allclose(xi, ref.cp_ref_xy[33], atol=1e-15)


def test_bad_arguments_are_refused() -> None:
    s = plan_in_place()
    with pytest.raises(ValueError, match=r"omega=0\.0"):
        sample_references(s, 0.0, 75, 0.02, 0.0, COM0)
    with pytest.raises(ValueError, match=r"ts_s=-0\.02"):
        sample_references(s, 0.0, 75, -0.02, OMEGA, COM0)
    with pytest.raises(ValueError, match=r"n=-1"):
        sample_references(s, 0.0, -1, 0.02, OMEGA, COM0)
    with pytest.raises(ValueError, match=r"com0_xy=\(nan, 0\.0\)"):
        sample_references(s, 0.0, 75, 0.02, OMEGA, (math.nan, 0.0))
    with pytest.raises(ValueError, match=r"cp_xy has shape \(3,\)"):
        com_from_cp(np.zeros(3), (0.0, 0.0), 0.02, OMEGA)


def test_sample_references_benchmark_reports_a_median_in_microseconds() -> None:
    """The cost is printed, not asserted: a time on a shared machine measures the machine
    (`pushlab bench` reports it beside the other per-tick costs)."""
    us = benchmark(n_calls=300)
    assert math.isfinite(us) and us > 0.0
    print(f"\nsample_references: {us:.0f} us median (the MPC runs it at 50 Hz)")


def _random_references(rng: np.random.Generator, schedule) -> tuple:  # type: ignore[no-untyped-def]
    t0 = float(rng.uniform(-1.0, schedule.t_walk_end_s + 2.0))
    omega, n, ts = (
        float(rng.uniform(2.5, 5.0)),
        int(rng.integers(0, 120)),
        float(rng.uniform(0.005, 0.05)),
    )
    t = np.arange(n + 1) * ts + t0
    knots = zmp_knots(schedule, COM0, t0, t0 + ts * n + TAIL_OMEGA_T / omega)
    return knots, t, omega


def _same_bits(a, b) -> bool:  # type: ignore[no-untyped-def]
    return all(
        x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
        for x, y in zip(a[:-1], b[:-1], strict=True)
    )


@pytest.mark.parametrize("planner", [False, True])
def test_the_compiled_references_are_the_numpy_references_bit_for_bit(planner: bool) -> None:
    """The MPC's path (`_sampled_compiled`: plain floats in numba around numpy's two exp
    calls) against the complex numpy code it replaces, on random times, rates, horizons."""
    if planner:
        vp = VelocityPlanner()
        vp.set_command(0.2, 0.05, 0.1)
        schedule = vp.update(6.0)  # walking forward, sideways and turning
    else:
        schedule = plan_in_place()
    rng = np.random.default_rng(7)
    for _ in range(400):
        knots, t, omega = _random_references(rng, schedule)
        fast = pattern._sampled_compiled(knots, t, omega)
        assert _same_bits(fast, sampled_reference(knots, t, omega))


def test_the_reference_kernels_under_cpython_equal_the_compiled_ones() -> None:
    rng = np.random.default_rng(3)
    schedule = plan_in_place()
    for _ in range(30):
        knots, t, omega = _random_references(rng, schedule)
        tk, zk = knots.t_s, pattern._xy(knots.zmp)
        w = np.exp((tk - tk[0]) * -omega)
        m, ns = len(tk), len(t)
        outs = []
        for at_knots, sampled in (
            (pattern.references_at_knots, pattern.references_sampled),
            (pattern.references_at_knots_compiled, pattern.references_sampled_compiled),
        ):
            work, seg, odt = np.empty((2 * m + 1, 2)), np.empty(ns, dtype=np.int64), np.empty(ns)
            at_knots(tk, zk, w, t, omega, work, seg, odt)
            out = (np.empty((ns, 2)), np.empty((ns, 2)), np.empty((ns, 2)))
            idx, ssp = np.empty(ns, dtype=knots.seg_step.dtype), np.empty(ns, dtype=bool)
            sampled(
                tk,
                zk,
                work,
                seg,
                odt,
                np.exp(odt),
                omega,
                knots.seg_step,
                knots.seg_ssp,
                *out,
                idx,
                ssp,
            )
            outs.append((work, seg, odt, *out, idx, ssp, None))
        assert _same_bits(*outs)


def test_long_spans_and_the_com_take_the_numpy_path() -> None:
    schedule = plan_in_place()
    # a span of knots over 300 / omega: cp_at_knots' chunks, the numpy code only
    long = sample_references(schedule, 0.0, 10, 0.02, OMEGA, COM0, tail_s=400.0 / OMEGA)
    t = np.arange(11) * 0.02
    knots = zmp_knots(schedule, COM0, 0.0, 0.2 + 400.0 / OMEGA)
    assert _same_bits(long, sampled_reference(knots, t, OMEGA))
    with_com = sample_references(schedule, 3.0, 10, 0.02, OMEGA, COM0, com_t0_xy=(0.0, 0.0))
    assert with_com.com_ref_xy is not None
