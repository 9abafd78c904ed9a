"""DSP scaler of eq. 8: fix-window gating, decay, clamping, closed form, tuned gains."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.session import SessionConfig
from controller.dsp_scaler import (
    DspScaler,
    DspScalerConfig,
    gain_for_target_scale,
    scale_after_constant_error,
)

# The scaler runs in the whole-body layer: 500 Hz by default (SessionConfig.wholebody_hz).
DT = 1.0 / SessionConfig().wholebody_hz
F_FIX = np.array([-0.10, -0.1225])
F_OPT = F_FIX + np.array([-0.02, 0.0])  # 2 cm further back than the frozen step
# Eq. 8 as printed: |F^opt − F^opt_fix| counted both ways (the default counts outward only,
# as the authors' code; test_default_counts_only_errors_that_extend_the_step).
BOTH_WAYS = DspScalerConfig(outward_only=False)


def _run(scaler: DspScaler, duration_s: float, in_fix: bool, f_opt=F_OPT) -> None:
    for _ in range(round(duration_s / DT)):
        scaler.update(DT, in_fix, f_opt, F_FIX)


def test_error_outside_the_fix_window_is_ignored() -> None:
    scaler = DspScaler(BOTH_WAYS)
    _run(scaler, 0.5, in_fix=False)
    assert np.all(scaler.S == 0.0) and scaler.s == 0.0


def test_error_inside_the_fix_window_grows_S_on_that_axis_only() -> None:
    scaler = DspScaler(BOTH_WAYS)
    _run(scaler, 0.05, True, F_FIX + np.array([-0.01, 0.0]))  # 1 cm: s stays below the clamp
    # Euler on dS/dt = K e − D S from 0: S = (K e / D) (1 − (1 − D dt)^n)
    kx = scaler.config.k_s[0]
    n = round(0.05 / DT)
    assert scaler.S[0] == pytest.approx(kx * 0.01 / 50.0 * (1 - (1 - 50.0 * DT) ** n), rel=1e-9)
    assert scaler.S[1] == 0.0
    assert scaler.s == pytest.approx(scaler.S[0] ** 2)


def test_sign_of_the_error_does_not_matter() -> None:
    a, b = DspScaler(BOTH_WAYS), DspScaler(BOTH_WAYS)
    _run(a, 0.05, True, F_FIX + np.array([-0.02, 0.01]))
    _run(b, 0.05, True, F_FIX + np.array([0.02, -0.01]))
    np.testing.assert_allclose(a.S, b.S, rtol=0, atol=1e-12)


def test_state_decays_with_D_outside_the_window() -> None:
    scaler = DspScaler(BOTH_WAYS)
    _run(scaler, 0.1, in_fix=True)
    s_end = scaler.S
    _run(scaler, 0.02, in_fix=False)
    # explicit Euler: exactly (1 - D dt)^n; that is e^{-D t} up to ~ D t * D dt / 2 (5 % at
    # D t = 1, D dt = 0.1)
    n = round(0.02 / DT)
    np.testing.assert_allclose(scaler.S, s_end * (1 - 50.0 * DT) ** n, rtol=1e-12)
    assert scaler.S[0] == pytest.approx(s_end[0] * math.exp(-50.0 * 0.02), rel=0.06)
    assert scaler.S[0] < 0.4 * s_end[0]


def test_scale_is_clamped_below_one_and_dsp_floored() -> None:
    scaler = DspScaler(DspScalerConfig(s_max=0.95, min_dsp_s=0.0, outward_only=False))
    _run(scaler, 0.1, True, F_FIX + np.array([-0.3, 0.2]))  # absurd 30 cm error
    assert float(scaler.S @ scaler.S) > 1.0
    assert scaler.s == 0.95
    assert scaler.t_dsp_scaled(0.3) == pytest.approx(0.015)
    # default floor: two 0.03 s transfers
    floored = DspScaler(DspScalerConfig(s_max=0.95, outward_only=False))
    _run(floored, 0.1, True, F_FIX + np.array([-0.3, 0.2]))
    assert floored.t_dsp_scaled(0.3) == 0.06
    assert floored.t_dsp_scaled(0.04) == 0.04  # a nominal below the floor is kept


def _run_coded(scaler: DspScaler, duration_s: float, f_opt, support=(0.0, 0.1225)) -> None:
    for _ in range(round(duration_s / DT)):
        scaler.update(DT, True, f_opt, F_FIX, np.array(support))


def test_coded_law_counts_only_outward_errors() -> None:
    """Step F_fix − u0 points back (−x) and right (−y): only errors that extend it count."""
    out, back_in, side_in = (DspScaler(DspScalerConfig.authors_code()) for _ in range(3))
    _run_coded(out, 0.05, F_FIX + np.array([-0.01, -0.01]))  # further back and right
    _run_coded(back_in, 0.05, F_FIX + np.array([+0.01, 0.0]))  # toward the support foot
    _run_coded(side_in, 0.05, F_FIX + np.array([0.0, +0.01]))
    assert out.S[0] > 0.0 and out.S[1] > 0.0
    assert np.all(back_in.S == 0.0) and np.all(side_in.S == 0.0)
    assert back_in.t_dsp_scaled(0.3) == 0.3


def test_coded_law_removes_norm_of_S_seconds_from_each_half_capped() -> None:
    cfg = DspScalerConfig.authors_code()
    small = DspScaler(cfg)
    _run_coded(small, 0.1, F_FIX + np.array([-0.004, 0.0]))
    # dS/dt = K e − D S from 0 over 0.1 s (Euler at DT): S_x = K e / D (1 − (1 − D DT)^n)
    n = round(0.1 / DT)
    r = 250.0 * 0.004 / 50.0 * (1.0 - (1.0 - 50.0 * DT) ** n)
    assert small.r_s == pytest.approx(r, rel=1e-9)
    assert small.t_dsp_scaled(0.3) == pytest.approx(0.3 - 2.0 * r, rel=1e-9)
    big = DspScaler(cfg)
    _run_coded(big, 0.1, F_FIX + np.array([-0.05, -0.05]))
    assert big.r_s == cfg.r_max_s == 0.08
    assert big.t_dsp_scaled(0.3) == pytest.approx(0.14)  # the paper's Fig. 4(a) value


def test_outward_rule_needs_the_support_foot() -> None:
    with pytest.raises(ValueError, match="outward_only needs support_xy"):
        DspScaler(DspScalerConfig.authors_code()).update(DT, True, F_OPT, F_FIX)


def test_unknown_law_is_rejected_with_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="law='fast' is unknown; valid laws: paper, coded"):
        DspScalerConfig(law="fast")


def test_s_max_of_one_or_more_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"s_max=1.0 must be in \[0, 1\)"):
        DspScalerConfig(s_max=1.0)


def test_disabled_scaler_keeps_s_zero_and_dsp_unchanged() -> None:
    scaler = DspScaler(DspScalerConfig(enabled=False))
    _run(scaler, 0.1, True)
    assert scaler.s == 0.0 and np.all(scaler.S == 0.0)
    assert scaler.t_dsp_scaled(0.3) == 0.3


def test_closed_form_matches_euler_integration() -> None:
    cfg = BOTH_WAYS
    scaler = DspScaler(cfg)
    error = (0.015, 0.004)
    _run(scaler, 0.1, True, F_FIX + np.array([error[0], -error[1]]))
    closed = scale_after_constant_error(cfg.k_s, cfg.d_s, error, 0.1)
    # growth to ~K e / D: Euler leaves (1 − D dt)^n = 0.9^50 = 0.0052 instead of e^-5 = 0.0067
    # of the way, 0.16 % on S, 0.3 % on s
    assert float(scaler.S @ scaler.S) == pytest.approx(closed, rel=4e-3)
    # with an initial state and a decay-only window (error 0); Euler's error on s is
    # 2 (0.9^5 / e^-0.5 − 1) = 5.3 % after 10 ms at D dt = 0.1
    s0 = tuple(scaler.S)
    _run(scaler, 0.01, False)
    assert float(scaler.S @ scaler.S) == pytest.approx(
        scale_after_constant_error(cfg.k_s, cfg.d_s, (0.0, 0.0), 0.01, s0), rel=0.06
    )


def test_authors_gains_give_a_tiny_scale_with_the_papers_law() -> None:
    cfg = DspScalerConfig.authors_fig4()
    s = scale_after_constant_error(cfg.k_s, cfg.d_s, (0.02, 0.0), 0.1)
    assert s == pytest.approx(0.00987, abs=1e-4)  # DSP 0.3 s -> 0.297 s only


def test_default_gains_against_the_constant_error_design_rule() -> None:
    # The design rule for a constant 2 cm error over the whole window gives K = 1838; the
    # simulated Fig. 4(a) error (against the plan's expected drift) grows from 0 to ~3 cm,
    # so the tuned K_x (1710, module docstring) is a little smaller. The simulated case itself
    # is pinned in test_methods.
    k = gain_for_target_scale(1.0 - 0.14 / 0.3, 0.02, 0.1, 50.0)
    assert k == pytest.approx(1838.1, abs=0.1)
    cfg = DspScalerConfig()
    assert cfg.k_s == (1710.0, 684.0) and cfg.d_s == (50.0, 50.0)
    assert cfg.law == "paper" and cfg.error_reference == "plan" and cfg.outward_only


def test_non_finite_step_counts_as_zero_error() -> None:
    scaler = DspScaler(BOTH_WAYS)
    _run(scaler, 0.01, True, np.array([np.nan, np.inf]))
    assert np.all(np.isfinite(scaler.S)) and scaler.s == 0.0


def test_unstable_time_step_is_rejected_with_the_range() -> None:
    with pytest.raises(ValueError, match=r"dt_s=0.05 must be in \(0, 0.02\)"):
        DspScaler().update(0.05, True, F_OPT, F_FIX)


def test_reset_clears_the_state() -> None:
    scaler = DspScaler(BOTH_WAYS)
    _run(scaler, 0.05, True)
    scaler.reset()
    assert scaler.s == 0.0 and np.all(scaler.S == 0.0)


def test_default_counts_only_errors_that_extend_the_step() -> None:
    """The default law (paper's s = ||S||^2) with the authors' outward rule: an error that
    extends the step grows S as eq. 8 would, one that shortens it (F^opt between the frozen
    step and the support foot) leaves S at zero."""
    u0 = np.array([0.0, 0.0])  # support foot; the frozen step lies back and to the right
    outward, inward = DspScaler(), DspScaler()
    for _ in range(round(0.05 / DT)):
        outward.update(DT, True, F_FIX + np.array([-0.01, -0.01]), F_FIX, u0)
        inward.update(DT, True, F_FIX + np.array([0.01, 0.01]), F_FIX, u0)
    both = DspScaler(BOTH_WAYS)
    _run(both, 0.05, True, F_FIX + np.array([-0.01, -0.01]))
    np.testing.assert_allclose(outward.S, both.S, rtol=0, atol=1e-15)
    assert outward.S[0] > 0.0 and outward.S[1] > 0.0
    assert np.all(inward.S == 0.0) and inward.t_dsp_scaled(0.3) == 0.3
