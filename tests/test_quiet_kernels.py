"""The quiet tick's two compiled calls (controller/walking/quiet_kernels.py) on random inputs:
each against its Python reference (the same source under CPython), and against the stages'
own Python they replace (`Estimator.update`'s and `Balance.update`'s arithmetic, `mean_yaw`,
`SupportFrame`; `LegTargets.update_floats`, `ContactFeedforward.update_floats`,
`Servo.track`), bit for bit. tests/test_quiet_tick.py checks the whole quiet tick against
the full one on walks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.session import Session, SessionConfig
from controller.frames import SupportFrame, mean_yaw
from controller.robot import TICK_FLOATS
from controller.types import Measurement
from controller.walking.quiet_kernels import (
    CAP_FLOATS,
    RES_FLOATS,
    quiet_body,
    quiet_body_compiled,
    quiet_estimate,
    quiet_estimate_compiled,
)
from controller.walking.stepping_tick import OUT_FLOATS

N = 300


def _bits(x: float) -> bytes:
    return np.float64(x).tobytes()


def _walker() -> object:
    """A walker of a 2 kHz walk in place, 1 s into walking (its stages in a real state)."""
    session = Session(SessionConfig(scenario="walk-in-place", wholebody_hz=2000))
    while session.time_s < 3.0:
        session.tick()
    return session.walker


@pytest.fixture(scope="module")
def walkers() -> tuple[object, object]:
    return _walker(), _walker()


def _random_state(rng: np.random.Generator, robot) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    qpos = np.zeros(robot.model.nq)
    qpos[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    # (MuJoCo's w, x, y, z); some yaws near +-pi, where mean_yaw wraps
    qpos[3:7] = quat / np.linalg.norm(quat)
    qpos[7:] = rng.uniform(-1.2, 1.2, robot.model.nq - 7)
    qvel = rng.normal(scale=2.0, size=robot.model.nv)
    return qpos, qvel


def _random_cap(rng: np.random.Generator) -> np.ndarray:
    cap = rng.uniform(-1.0, 1.0, CAP_FLOATS)
    cap[0] = rng.uniform(0.0, 0.2)  # alpha
    cap[1], cap[17] = rng.uniform(2.0, 4.0, 2)  # the two omegas
    cap[2] = rng.integers(0, 3)  # support: mean heading, left, right
    cap[3] = rng.uniform(0.0, 10.0)  # plan start
    cap[4] = 0.02
    cap[18] = rng.choice((0.0005, 0.002))
    return cap


def test_quiet_estimate_is_its_python_and_the_stages_arithmetic(walkers):
    """Random states (any heading, so the feet's mean yaw wraps), random filter and CoM
    reference values, times before, inside and after the plan's first interval: the
    compiled call gives its reference's bits, which are those of the estimator's and the
    balance's own operations (written out here as the stages write them)."""
    robot = walkers[0].robot
    rng = np.random.default_rng(41)
    for _ in range(N):
        qpos, qvel = _random_state(rng, robot)
        cap = _random_cap(rng)
        t = cap[3] + rng.uniform(-0.01, 0.03)  # frac below 0, inside, above 1
        fx0, fy0, gx0, gy0 = rng.uniform(-1.0, 1.0, 4).tolist()
        out = []
        for fn in (quiet_estimate_compiled, quiet_estimate):
            res = np.full(RES_FLOATS, np.nan)
            fn(qpos, qvel, *robot.update_arrays, cap, t, fx0, fy0, gx0, gy0, res)
            robot.updated()
            out.append(res)
        assert out[0].tobytes() == out[1].tobytes()
        r = out[0].tolist()
        robot.update(qpos, qvel)  # the robot's own update: the same floats first
        assert np.array(r[:TICK_FLOATS]).tobytes() == np.array(robot.tick_floats).tobytes()
        cx, cy, _, vx, vy, _, lx, ly, yaw_l, rx, ry, yaw_r = robot.tick_floats[:12]
        a, omega = cap[0], cap[1]
        fx, fy = fx0, fy0
        fx += a * (vx - fx)
        fy += a * (vy - fy)
        mid = mean_yaw(yaw_l, yaw_r)
        yaw = (mid, yaw_l, yaw_r)[int(cap[2])]
        frame = SupportFrame(yaw)
        frac = min(1.0, max(0.0, (t - cap[3]) / cap[4]))
        # Balance.update's interpolation of the plan's first interval and the CoM reference
        (p0x, p0y, p1x, p1y), (z0x, z0y, z1x, z1y), (r0x, r0y, r1x, r1y) = (
            cap[5:9].tolist(),
            cap[9:13].tolist(),
            cap[13:17].tolist(),
        )
        w, dt = cap[17], cap[18]
        crx, cry = r0x + frac * (r1x - r0x), r0y + frac * (r1y - r0y)
        gx, gy = gx0, gy0
        gx += dt * w * (crx - gx)
        gy += dt * w * (cry - gy)
        want = (
            fx, fy, cx + fx / omega, cy + fy / omega, mid, yaw, frame.c, frame.s,
            p0x + frac * (p1x - p0x), p0y + frac * (p1y - p0y),
            z0x + frac * (z1x - z0x), z0y + frac * (z1y - z0y),
            crx, cry, gx, gy, w * (crx - gx), w * (cry - gy),
        )  # fmt: skip
        assert [_bits(v) for v in r[TICK_FLOATS:]] == [_bits(v) for v in want]


def _body_inputs(rng: np.random.Generator) -> dict:
    t_ssp = rng.uniform(0.3, 1.0)
    return dict(
        swing=int(rng.integers(-1, 2)),
        contact_l=bool(rng.integers(2)),
        contact_r=bool(rng.integers(2)),
        refresh=bool(rng.integers(2)),
        lift=tuple(rng.uniform(-0.5, 0.5, 3).tolist()),
        f_des=tuple(rng.uniform(-0.5, 0.5, 2).tolist()),
        t_sw=rng.uniform(0.0, t_ssp),
        t_ssp=t_ssp,
        target_yaw=rng.uniform(-4.0, 4.0),
    )


def test_quiet_body_is_its_python_and_the_stages_wrappers(walkers):
    """The leg targets, the contact feed-forward and the servo of a quiet tick in one call,
    on random states, swings, contacts and refreshes, against (a) its Python reference and
    (b) the three stages' own calls on a twin walker in the same state: the same q_ref,
    q̇_ref, τ_ff and τ, and the same stage state afterwards (the stance holds, the L̇
    filter, the packed leg inputs), call after call."""
    fast, twin = walkers
    rng = np.random.default_rng(42)
    for fn in (quiet_body_compiled, quiet_body):
        for _ in range(N // 2):
            qpos, qvel = _random_state(rng, fast.robot)
            x = _body_inputs(rng)
            res = np.full(RES_FLOATS, np.nan)
            cap = _random_cap(rng)
            g = rng.uniform(-1.0, 1.0, 4).tolist()
            quiet_estimate_compiled(qpos, qvel, *fast.robot.update_arrays, cap, 1.0, *g, res)
            fast.robot.updated()
            twin.robot.update(qpos, qvel)
            r = res.tolist()
            fx, fy, _, _, mid_yaw, yaw, _, _, pdx, pdy = r[TICK_FLOATS : TICK_FLOATS + 10]
            gx, gy, vrx, vry = r[TICK_FLOATS + 14 : TICK_FLOATS + 18]
            cx, cy, _, _, _, _, lx, ly, _, rx, ry, _ = r[:12]
            side = (None, "l", "r")[x["swing"] + 1]
            n = 33
            q_ref, tau_ff, tau = np.empty(n), np.empty(n), np.empty(n)
            legs = fast.legs
            qd_ref = legs._qd_ref.copy() if x["refresh"] else legs._qd_ref
            fn(
                fast.robot.tick_buffer, res, x["swing"], x["contact_l"], x["contact_r"],
                x["refresh"], *x["lift"], *x["f_des"], x["t_sw"], x["t_ssp"], x["target_yaw"],
                legs._inputs, legs._consts, legs._hold, legs.q_stand, q_ref, qd_ref,
                fast.contact._state, fast.contact._consts, fast.robot.kin.leg_momentum,
                fast.robot.kin.sole_jac, fast.robot.kin.com_jac, tau_ff, fast.servo.kp,
                fast.servo.kd, qpos, qvel, tau,
            )  # fmt: skip
            legs._qd_ref = qd_ref
            legs._ff_swing_side = side
            # the stages' own calls on the twin (its refresh forced to the same answer)
            twin.legs._ff_swing_side = side if not x["refresh"] else "no such side"
            meas = Measurement(
                0.0, qpos, qvel, np.zeros(6), np.zeros(6), x["contact_l"], x["contact_r"]
            )
            want_q, want_qd = twin.legs.update_floats(
                meas, side, False, mid_yaw, gx, gy, vrx, vry, fx, fy, *x["lift"], *x["f_des"],
                x["t_sw"], x["t_ssp"], x["target_yaw"],
            )  # fmt: skip
            want_ff = twin.contact.update_floats(
                cx, cy, pdx, pdy, lx, ly, rx, ry, side, SupportFrame(yaw), mid_yaw
            )
            want_tau = twin.servo.track(meas, want_q, want_qd, want_ff).torque
            for got, want in ((q_ref, want_q), (qd_ref, want_qd), (tau_ff, want_ff)):
                assert got.tobytes() == want.tobytes()
            assert tau.tobytes() == want_tau.tobytes()
            for a, b in (
                (legs._hold, twin.legs._hold),
                (legs._inputs, twin.legs._inputs),
                (fast.contact._state, twin.contact._state),
            ):
                assert a.tobytes() == b.tobytes()
            assert math.isfinite(float(np.abs(tau).sum()))


def test_the_quiet_tick_call_is_its_python_on_a_pushed_walk_and_on_wild_states():
    """`quiet_whole_body` (the quiet tick's one call) against its Python reference on every
    quiet tick of Fig. 3(a) at 2 kHz with the DSP scaler: on the tick's own inputs and on the
    same inputs with the CoM velocity filter and the CoM reference thrown off by up to
    1 m/s and 0.3 m (no refusal there: the relaxed solve answers), and with a NaN CP (where
    the closed form refuses). Each run
    starts from copies of the same arrays; the same return, the same floats in every output
    and state array (the stepping tick's own time aside), in all three stepping modes (none,
    built, latched) and through refusals."""
    from app.core.session import scenario_pushes
    from controller.walking.quiet_kernels import CAP_STEP_MODE, quiet_whole_body

    config = SessionConfig(
        scenario="paper-fig3a", method="proposed", dsp_scaler=True, wholebody_hz=2000
    )
    session = Session(config)
    for p in scenario_pushes(config.scenario, session.config):
        session.add_push(p)
    quiet = session.walker.quiet
    compiled_call = quiet._kernel
    rng = np.random.default_rng(43)
    seen = {"modes": set(), "refused": 0, "calls": 0}

    def run(fn, args):  # noqa: ANN001, ANN202
        copies = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
        ok = fn(*copies)
        return ok, [a for a in copies if isinstance(a, np.ndarray)]

    def shadow(*args):  # noqa: ANN002, ANN202
        args = list(args)
        cap = args[9]
        seen["modes"].add(float(cap[CAP_STEP_MODE]))
        wild = list(args)
        wild[11:15] = (
            args[11] + rng.uniform(-1.0, 1.0), args[12] + rng.uniform(-1.0, 1.0),
            args[13] + rng.uniform(-0.3, 0.3), args[14] + rng.uniform(-0.3, 0.3),
        )  # fmt: skip
        broken = list(args)  # a NaN filtered CoM velocity, so a NaN CP: no optimum at all
        broken[11] = math.nan
        for case in (args, wild, broken):
            ok_c, out_c = run(compiled_call, case)
            ok_p, out_p = run(quiet_whole_body, case)
            assert ok_c == ok_p
            seen["refused"] += not ok_c
            seen["calls"] += 1
            for a, b in zip(out_c, out_p, strict=True):
                if a.shape == (OUT_FLOATS,):  # the stepping tick's answer: its own time aside
                    a, b = a[:-1], b[:-1]
                assert a.tobytes() == b.tobytes()
        return compiled_call(*args)

    quiet._kernel = shadow
    while session.time_s < 6.0 and not session.sim.fallen:
        session.tick()
    assert not session.sim.fallen
    assert seen["modes"] == {0.0, 1.0, 2.0}
    assert seen["calls"] > 10_000 and seen["refused"] > 0


def test_the_kernels_clock_is_perf_counters_clock():
    """`controller.jit.monotonic_ns` in compiled code reads the clock `time.perf_counter_ns`
    reads (a compiled call's reading lies between two Python readings around it), and it
    times work: a longer loop takes longer."""
    import time

    import numba

    from controller.jit import monotonic_ns

    @numba.njit
    def timed(n: int) -> tuple[int, int, float]:
        t0 = monotonic_ns()
        acc = 0.0
        for i in range(n):
            acc += math.sqrt(i + acc)
        return t0, monotonic_ns() - t0, acc

    timed(10)
    before = time.perf_counter_ns()
    t0, short_ns, _ = timed(1_000)
    after = time.perf_counter_ns()
    assert before <= t0 <= after
    _, long_ns, _ = timed(1_000_000)
    assert 0 <= short_ns < long_ns
