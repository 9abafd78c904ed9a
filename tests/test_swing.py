"""Swing-foot trajectory: endpoints, end velocities, apex, re-targeting continuity."""

from __future__ import annotations

import numpy as np
import pytest

from controller.swing import SwingState, swing_position, swing_trajectory

T = 0.6
LIFT = (0.0, -0.1025)
TARGET = (0.05, -0.1125)
DT = 0.0005  # 2 kHz control tick


def test_endpoints_and_clamp() -> None:
    s0 = swing_trajectory(0.0, T, LIFT, TARGET, liftoff_yaw_rad=0.1, target_yaw_rad=0.3)
    np.testing.assert_allclose(s0.pos_xyz, (*LIFT, 0.0), atol=1e-15)
    assert s0.yaw_rad == pytest.approx(0.1)
    s1 = swing_trajectory(T, T, LIFT, TARGET, liftoff_yaw_rad=0.1, target_yaw_rad=0.3)
    np.testing.assert_allclose(s1.pos_xyz, (*TARGET, 0.0), atol=1e-15)
    assert s1.yaw_rad == pytest.approx(0.3)
    late = swing_trajectory(T + 0.2, T, LIFT, TARGET)  # beyond T: stays landed
    np.testing.assert_allclose(late.pos_xyz, (*TARGET, 0.0), atol=1e-15)
    np.testing.assert_allclose(late.vel_xyz, 0.0, atol=0.0)
    early = swing_trajectory(-0.1, T, LIFT, TARGET)
    np.testing.assert_allclose(early.pos_xyz, (*LIFT, 0.0), atol=1e-15)


def test_end_velocities_are_zero_and_velocity_is_the_derivative() -> None:
    for t in (1e-9, T - 1e-9):
        s = swing_trajectory(t, T, LIFT, TARGET, target_yaw_rad=0.2)
        np.testing.assert_allclose(s.vel_xyz, 0.0, atol=1e-6)
        assert abs(s.yaw_rate_radps) < 1e-6
    for t in (0.1, 0.25, 0.31, 0.5):
        eps = 1e-6
        a = swing_trajectory(t - eps, T, LIFT, TARGET, target_yaw_rad=0.2)
        b = swing_trajectory(t + eps, T, LIFT, TARGET, target_yaw_rad=0.2)
        s = swing_trajectory(t, T, LIFT, TARGET, target_yaw_rad=0.2)
        np.testing.assert_allclose(s.vel_xyz, (b.pos_xyz - a.pos_xyz) / (2 * eps), atol=1e-7)
        assert s.yaw_rate_radps == pytest.approx((b.yaw_rad - a.yaw_rad) / (2 * eps), abs=1e-7)


def test_apex_height_at_mid_ssp() -> None:
    mid = swing_trajectory(T / 2, T, LIFT, TARGET)
    assert mid.pos_xyz[2] == pytest.approx(0.055, abs=1e-15)
    assert mid.vel_xyz[2] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(mid.pos_xyz[:2], np.add(LIFT, TARGET) / 2, atol=1e-15)
    zs = [swing_trajectory(t, T, LIFT, TARGET).pos_xyz[2] for t in np.linspace(0, T, 601)]
    assert max(zs) == pytest.approx(0.055, abs=1e-15)
    assert min(zs) == 0.0
    assert swing_position(T / 4, T, LIFT, TARGET)[2] == pytest.approx(0.055 / 2)


def _run(t_change: float, new_target: tuple[float, float], use_prev: bool) -> list[SwingState]:
    states: list[SwingState] = []
    prev = None
    for i in range(round(T / DT) + 1):
        t = i * DT
        target = TARGET if t < t_change else new_target
        s = swing_trajectory(t, T, LIFT, target, prev=prev if use_prev else None)
        states.append(s)
        prev = s
    return states


def test_retargeting_mid_swing_is_continuous_with_prev() -> None:
    new = (0.12, -0.16)
    states = _run(0.3, new, use_prev=True)
    pos = np.array([s.pos_xyz for s in states])
    vel = np.array([s.vel_xyz for s in states])
    assert np.abs(np.diff(pos, axis=0)).max() < 1e-3  # < 1 mm per 0.5 ms tick: no jump
    # Velocity has no jump either: per tick it changes by |acceleration| * dt only, with the
    # acceleration of re-planning 7 cm over the remaining 0.3 s below 6 m/s^2.
    assert np.abs(np.diff(vel[:, :2], axis=0)).max() < 6.0 * DT
    np.testing.assert_allclose(pos[-1], (*new, 0.0), atol=1e-15)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-15)
    # Just before touch-down the foot is already there and slow.
    assert np.abs(pos[-2, :2] - new).max() < 1e-5


def test_retargeting_without_prev_jumps_by_d_times_s() -> None:
    new = (0.12, -0.16)
    pos = np.array([s.pos_xyz for s in _run(0.3, new, use_prev=False)])
    jump = np.abs(np.diff(pos[:, :2], axis=0)).max(axis=0)
    # s(0.5) = 0.5: half the target step appears within one tick.
    np.testing.assert_allclose(jump, 0.5 * np.abs(np.subtract(new, TARGET)), rtol=0.02)


def test_prev_with_fixed_target_reproduces_the_cubic() -> None:
    with_prev = _run(10.0, TARGET, use_prev=True)
    stateless = _run(10.0, TARGET, use_prev=False)
    for a, b in zip(with_prev, stateless, strict=True):
        np.testing.assert_allclose(a.pos_xyz, b.pos_xyz, atol=1e-12)
        np.testing.assert_allclose(a.vel_xyz, b.vel_xyz, atol=1e-9)


def test_shorter_ssp_mid_swing_stays_continuous_with_prev() -> None:
    prev = None
    pos = []
    t_ssp = T
    for i in range(1200):
        t = i * DT
        if t >= 0.2:
            t_ssp = 0.5  # the stepping controller shortens the SSP
        s = swing_trajectory(t, t_ssp, LIFT, TARGET, prev=prev)
        pos.append(s.pos_xyz)
        prev = s
        if t >= t_ssp:
            break
    p = np.array(pos)
    assert np.abs(np.diff(p[:, :2], axis=0)).max() < 1e-3
    np.testing.assert_allclose(p[-1], (*TARGET, 0.0), atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t_ssp_s": 0.0}, r"t_ssp_s=0\.0"),
        ({"t_ssp_s": float("nan")}, r"t_ssp_s=nan"),
        ({"height_m": -0.01}, r"height_m=-0\.01"),
        ({"target_xy": (0.0, float("inf"))}, r"target_xy=\(0\.0, inf\)"),
        ({"liftoff_xy": (0.0, 0.0, 0.0)}, r"liftoff_xy=\(0\.0, 0\.0, 0\.0\)"),
    ],
)
def test_bad_inputs_are_refused(kwargs: dict, match: str) -> None:
    args = {"t_s": 0.1, "t_ssp_s": T, "liftoff_xy": LIFT, "target_xy": TARGET, **kwargs}
    height = args.pop("height_m", 0.055)
    with pytest.raises(ValueError, match=match):
        swing_trajectory(
            args["t_s"], args["t_ssp_s"], args["liftoff_xy"], args["target_xy"], height_m=height
        )


def test_fast_swing_pose_matches_the_validated_trajectory():
    from controller.swing import swing_pose, swing_trajectory

    rng = np.random.default_rng(4)
    for _ in range(200):
        t_ssp = rng.uniform(0.4, 0.8)
        t = rng.uniform(-0.1, t_ssp + 0.1)
        lo, tg = rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.3, 0.3, 2)
        yaw0, yaw1 = rng.uniform(-0.5, 0.5, 2)
        ref = swing_trajectory(
            t, t_ssp, lo, tg, liftoff_yaw_rad=yaw0, target_yaw_rad=yaw1, height_m=0.055
        )
        x, y, z, yaw = swing_pose(t, t_ssp, lo, tg, yaw0, yaw1, 0.055)
        np.testing.assert_allclose([x, y, z], ref.pos_xyz, atol=1e-12)
        assert yaw == pytest.approx(ref.yaw_rad, abs=1e-12)
