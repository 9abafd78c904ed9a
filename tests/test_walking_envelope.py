"""The walking envelope: turning past ±180°, boxes in the support frame, consistent bounds,
the DSP scaler idle when nothing happened, and a coarse `pushlab envelope` grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.batch.envelope import envelope_commands, run_envelope
from app.core.episode import EpisodeConfig, run_episode
from app.core.session import Session, SessionConfig
from controller.footsteps import StepLimits
from controller.methods import method_names, method_spec

pytestmark = pytest.mark.slow


def test_a_720_degree_turn_is_walked_without_a_failure() -> None:
    lim = StepLimits()
    cfg = SessionConfig(scenario="walk", method="proposed", yaw_rate_radps=lim.max_yaw_rate_radps)
    r = run_episode(EpisodeConfig(cfg, duration_s=44.0))
    assert r.survived, r.fall_reason
    # 0.3 rad a step (the planner's clamp) over ~46 steps: more than two full turns, read from
    # MuJoCo's pelvis orientation (unwrapped)
    assert r.heading_turned_rad is not None and r.heading_turned_rad > 4 * math.pi
    assert r.mpc_failures == 0 and r.max_cp_error_m is not None and r.max_cp_error_m < 0.05


def _spy_mpc(
    session: Session,
) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Record (time, zmp_lb, zmp_ub, df_lb, df_ub) of every MPC solve of the session."""
    assert session.walker is not None
    mpc = session.walker.mpc
    calls: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    solve = mpc.solve

    def spy(xi, xi_ref, lb, ub, s_f, prev, df_lb, df_ub):  # noqa: ANN001, ANN202
        calls.append((session.time_s, lb.copy(), ub.copy(), df_lb.copy(), df_ub.copy()))
        return solve(xi, xi_ref, lb, ub, s_f, prev, df_lb, df_ub)

    mpc.solve = spy  # type: ignore[method-assign]
    return calls


def _site_yaw(session: Session, site: str) -> float:
    """Yaw of a MuJoCo site, from its rotation matrix (not from the controller)."""
    xmat = session.sim.data.site_xmat[session.sim.model.site(site).id].reshape(3, 3)
    return math.atan2(xmat[1, 0], xmat[0, 0])


def test_zmp_box_turns_with_the_support_foot() -> None:
    """After a quarter turn the ±0.10 m sagittal ZMP box lies along world y: the MPC is
    given it in the support foot's frame, whose yaw is the foot's yaw in MuJoCo."""
    s = Session(SessionConfig(scenario="walk", method="proposed", yaw_rate_radps=0.8))
    calls = _spy_mpc(s)
    checked = 0
    while s.time_s < 9.5 and checked < 20:
        s.tick()
        tel = s.telemetry
        if tel is None or tel.phase != "ssp" or not calls or calls[-1][0] != s.time_s - s.sim.dt_s:
            continue
        support = "l_sole_site" if s.schedule.step(tel.step_index).support == "L" else "r_sole_site"
        yaw = _site_yaw(s, support)
        if abs(math.sin(yaw)) < 0.7:
            continue  # not turned enough yet
        assert tel.support_yaw_rad == pytest.approx(yaw, abs=1e-6)
        _, lb, ub, df_lb, df_ub = calls[-1]
        np.testing.assert_allclose(ub - lb, np.tile([0.20, 0.14], (len(lb), 1)), atol=1e-9)
        # world-axis extent of that box: 0.14 m sagittal width now spans world x less
        c, sn = abs(math.cos(yaw)), abs(math.sin(yaw))
        width_x = tel.zmp_ub_xy[0] - tel.zmp_lb_xy[0]
        assert width_x == pytest.approx(2 * (0.10 * c + 0.07 * sn), abs=1e-6)
        checked += 1
    assert s.walker is not None and not s.sim.fallen
    assert checked >= 5


@pytest.mark.parametrize(
    ("vx", "vy", "wz", "push"),
    [(0.2, 0.0, 0.8, None), (-0.1, 0.06, -0.8, None), (0.0, 0.0, 0.0, (300.0, 60.0, 5.9))],
)
def test_mpc_bounds_are_consistent_on_every_solve(vx, vy, wz, push) -> None:  # noqa: ANN001
    """lower < upper on every ZMP sample and ΔF of every solve, walking, turning and pushed
    (a zero-width or inverted box made piqp report PIQP_PRIMAL_INFEASIBLE)."""
    from app.core.pushes import Push

    pushes = () if push is None else (Push(push[0], push[1], push[2], 0.2),)
    s = Session(
        SessionConfig(
            scenario="walk",
            method="proposed",
            vx_mps=vx,
            vy_mps=vy,
            yaw_rate_radps=wz,
            pushes=pushes,
        )
    )
    calls = _spy_mpc(s)
    while s.time_s < 9.0 and not s.sim.fallen:
        s.tick()
    assert len(calls) > 400
    for _, lb, ub, df_lb, df_ub in calls:
        assert np.all(lb < ub) and np.all(df_lb < df_ub)
    assert s.walker is not None and s.walker.mpc_failure_counts == {}


@pytest.mark.parametrize(
    "method, vx",
    [
        ("proposed", 0.0),
        ("proposed", StepLimits().max_vx_mps),
        ("proposed", StepLimits().min_vx_mps),
        # Khadiv's weights (cheap steps) make F^opt the most sensitive to CP error
        ("krause", StepLimits().max_vx_mps),
    ],
)
def test_dsp_scaler_is_idle_when_nothing_happened(method: str, vx: float) -> None:
    cfg = SessionConfig(scenario="walk", method=method, dsp_scaler=True, vx_mps=vx)
    r = run_episode(EpisodeConfig(cfg, duration_s=14.0))
    assert r.survived
    dsps = [st["t_dsp_s"] for st in r.steps[:-1]]
    assert len(dsps) >= 12
    # no double support changed by more than 5 % (measured 2026-12-17, 30 s: at most 1 %
    # for proposed, 2.7 % for krause at 0.2 m/s; krause fell there, or cut DSPs to the
    # 0.06 s floor, before the swing leg's L̇ went into the contact feed-forward)
    assert max(abs(d - 0.3) for d in dsps) <= 0.05 * 0.3, dsps


# Rows outside the 5 % DSP promise: none since the scaler counts outward errors only (the
# authors' rule, controller/dsp_scaler.py). Before (20 s coarse grid, 2026-12-17): krause and
# instant-cp at (0.2, -0.06, -0.8), instant-cp at (0.2, 0, 0) and proposed-code at
# (0.2, -0.06, -0.8), 5-12 % short unpushed. Kept as a set so that a row that leaves the
# promise is named in the failure.
DSP_SHORT_KNOWN: set[tuple[str, float, float, float]] = set()


def test_coarse_envelope_grid_walks_with_every_row_ok() -> None:
    """The coarse grid (each axis at its limit, one combination) for every method: the
    stepping ones with the DSP scaler on (their stepping QP runs either way; the scaler adds
    its DSP to check), `fixed` without (it has no stepping QP). The full grid, both scaler
    settings and 60 s a row: `pushlab envelope` (README, "Walking envelope")."""
    stepping = [m for m in method_names() if method_spec(m).stepping is not None]
    rows, _ = run_envelope(stepping, [True], "coarse", seconds=20.0, workers=2)
    rows += run_envelope(["fixed"], [False], "coarse", seconds=20.0, workers=2)[0]
    assert len(rows) == (len(stepping) + 1) * len(envelope_commands(grid="coarse"))
    assert all(r.survived and r.mpc_failures == 0 for r in rows), [
        (r.method, r.vx_mps, r.vy_mps, r.yaw_rate_radps) for r in rows if not r.survived
    ]
    assert all(r.heading_turned_deg is not None for r in rows)
    bad = {(r.method, r.vx_mps, r.vy_mps, r.yaw_rate_radps) for r in rows if not r.ok()}
    assert bad == DSP_SHORT_KNOWN, bad
    wide = [(r.method, r.t_dsp_min_s, r.t_dsp_max_s) for r in rows if not r.ok(dsp_tolerance=0.15)]
    assert not wide, wide
