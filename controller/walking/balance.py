"""Stage 2, balance: the MPC every ``mpc_every_ticks`` in the support frame, and between its
solves the interpolated desired ZMP P₀, ZMP reference and CP reference, and the CoM reference.

The MPC runs synchronously in the same thread (piqp and pinocchio hold the GIL: a background
thread would starve the physics, stack notes). Which MPC runs is the method's
(controller/methods.py, `build_balance_mpc`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.cp_mpc import MpcSolution, selection_matrix
from controller.footsteps import Phase, StepSchedule
from controller.frames import SupportFrame
from controller.methods import MethodSpec, build_balance_mpc
from controller.pattern import PatternSamples, sample_references
from controller.walking.config import WalkingConfig
from controller.walking.estimate import Feet
from controller.walking.landing import Liftoff, reach_interval, swing_anchor
from controller.walking.limits import on_box


class MpcPlan(NamedTuple):
    """The last MPC solve: its solution in world frame (ZMP P, ΔF, predicted CP), the pattern
    references it tracked, when it was made [s], and the support frame it was built in."""

    solution: MpcSolution
    ref: PatternSamples
    t0_s: float
    frame: SupportFrame
    # (P₀, P₁), (ZMP ref 0, 1), (CP ref 0, 1) as (x0, y0, x1, y1) floats: what a tick
    # interpolates between
    first: tuple[tuple[float, float, float, float], ...]
    # the ZMP box's half-extents along world x and y [m] (it lives in ``frame``)
    zmp_box_world: tuple[float, float]
    # the bounds this solve's P₀ and ΔF₁ sit on (controller/walking/limits.py)
    limits: tuple[str, ...] = ()


class BalanceRef(NamedTuple):
    """This tick's balance references, world xy [m] (velocities [m/s]): the MPC's desired ZMP
    P₀, the pattern's ZMP and CP references (interpolated between solves), the CoM reference
    and its velocity ω (ξ_ref − c_ref); ``plan`` the MPC solve they come from."""

    zmp_des_x: float
    zmp_des_y: float
    zmp_ref_x: float
    zmp_ref_y: float
    cp_ref_x: float
    cp_ref_y: float
    com_ref_x: float
    com_ref_y: float
    vcom_ref_x: float
    vcom_ref_y: float
    plan: MpcPlan


def sampled_at(
    samples: np.ndarray, t0_s: float, ts_s: float, t_query: float
) -> tuple[float, float]:
    """Linear interpolation of an (n, 2) trajectory sampled every ts_s from t0_s, clamped to
    its horizon."""
    j = (t_query - t0_s) / ts_s
    j = min(max(j, 0.0), len(samples) - 1.0)
    i = min(int(j), len(samples) - 2)
    f = j - i
    (x0, y0), (x1, y1) = samples[i : i + 2].tolist()
    return x0 + f * (x1 - x0), y0 + f * (y1 - y0)


def df_bounds(
    config: WalkingConfig,
    schedule: StepSchedule,
    k: int,
    frame: SupportFrame,
    feet: Feet,
    phase: Phase,
    liftoff: Liftoff | None,
) -> tuple[np.ndarray, np.ndarray]:
    """ΔF bounds (rows: next step, the one after; columns: sagittal, lateral of the support
    ``frame``): sagittal within ±df_half_x_m of where the foot is headed (`swing_anchor`)
    and within the leg reach of its support foot; lateral never toward the other leg.
    lower < upper always (piqp calls a zero-width box infeasible)."""
    cfg = config
    lb = np.full((2, 2), -1.0)  # steps outside the schedule: ΔF moves nothing there
    ub = np.full((2, 2), 1.0)
    for j in range(2):
        kk = k + j  # step whose swing foot lands at support of kk+1
        if kk < 0 or kk >= schedule.n_steps:
            continue
        st = schedule.step(kk)
        planned_x, _ = frame.to_local(*schedule.landing_xy(kk))
        if j == 0:
            side = "l" if st.swing == "L" else "r"
            anchor_x, _ = frame.to_local(*swing_anchor(schedule, kk, feet.xy[side], phase, liftoff))
        else:
            anchor_x = planned_x
        # Leg reach: a landing more than max_step_x_m from its support foot straightens
        # the legs (the paper's "kinematic constraints to avoid the singularity of legs").
        support_x, _ = frame.to_local(*st.support_xy)
        lo, hi = reach_interval(anchor_x, cfg.df_half_x_m, support_x, cfg.max_step_x_m)
        lb[j, 0], ub[j, 0] = lo - planned_x, hi - planned_x
        if st.swing == "R":
            lb[j, 1], ub[j, 1] = -cfg.df_y_outward_m, cfg.df_y_inward_m
        else:
            lb[j, 1], ub[j, 1] = -cfg.df_y_inward_m, cfg.df_y_outward_m
    return lb, ub


class Balance:
    """Owns the balance MPC (its warm-started solver), its last plan, the ZMP it last
    commanded, failed solves by status, and the CoM reference."""

    def __init__(
        self,
        spec: MethodSpec,
        config: WalkingConfig,
        schedule: StepSchedule,
        omega_per_s: float,
        com0_xy: np.ndarray,
    ) -> None:
        cfg = self.config = config
        self.schedule = schedule
        self.omega = omega_per_s
        self.mpc = build_balance_mpc(
            spec,
            omega_per_s,
            cfg.mpc_horizon,
            cfg.mpc_ts_s,
            cp_mpc=cfg.cp_mpc,
            zmp_mpc=cfg.zmp_mpc,
            instant_cp=cfg.instant_cp,
        )
        self._com0_xy = com0_xy[:2].copy()
        self._zmp_half = np.array([cfg.zmp_half_x_m, cfg.zmp_half_y_m])  # read only
        self._c_ref = (float(com0_xy[0]), float(com0_xy[1]))
        self._zmp_prev = com0_xy[:2].copy()
        self._plan: MpcPlan | None = None
        # Only eq. 6 with footstep variables has a ΔF to bind (the others hold ΔF = 0).
        self._has_df = spec.mpc == "cp-mpc-df"
        self.failure_counts: dict[str, int] = {}  # failed MPC solves by solver status

    def update(
        self,
        t: float,
        xi: np.ndarray,
        phase: Phase,
        frame: SupportFrame,
        feet: Feet,
        liftoff: Liftoff | None,
        solve: bool,
        dt: float,
    ) -> BalanceRef:
        """The references for time t; with ``solve`` a new MPC plan first (``liftoff``: the
        swing as the last tick left it, for the ΔF bounds)."""
        if solve:
            self._plan = self._solve(t, xi, phase, frame, feet, liftoff)
        plan = self._plan
        assert plan is not None
        frac = min(1.0, max(0.0, (t - plan.t0_s) / self.config.mpc_ts_s))
        (p0x, p0y, p1x, p1y), (z0x, z0y, z1x, z1y), (r0x, r0y, r1x, r1y) = plan.first
        pdx, pdy = p0x + frac * (p1x - p0x), p0y + frac * (p1y - p0y)  # desired ZMP P₀
        zrx, zry = z0x + frac * (z1x - z0x), z0y + frac * (z1y - z0y)
        crx, cry = r0x + frac * (r1x - r0x), r0y + frac * (r1y - r0y)  # reference CP
        # CoM reference consistent with the CP reference: ċ = ω (ξ_ref − c). (Driving it with
        # the MPC's predicted CP instead was tried: the servo then stops correcting and the
        # robot falls within 8 s of walking.)
        w = self.omega
        gx, gy = self._c_ref
        gx += dt * w * (crx - gx)
        gy += dt * w * (cry - gy)
        self._c_ref = (gx, gy)
        vrx, vry = w * (crx - gx), w * (cry - gy)  # reference CoM velocity
        return BalanceRef(pdx, pdy, zrx, zry, crx, cry, gx, gy, vrx, vry, plan)

    def _solve(
        self,
        t: float,
        xi: np.ndarray,
        phase: Phase,
        frame: SupportFrame,
        feet: Feet,
        liftoff: Liftoff | None,
    ) -> MpcPlan:
        """One MPC solve, built in the support foot's frame (its ZMP box and ΔF bounds are
        sagittal/lateral, controller/frames.py); the solution is kept in world frame."""
        cfg = self.config
        sched = self.schedule
        k = phase.k
        n = cfg.mpc_horizon
        ref = sample_references(sched, t, n, cfg.mpc_ts_s, self.omega, self._com0_xy)
        zmp_ref_l = frame.rows_to_local(ref.zmp_ref_xy[:n])
        half = self._zmp_half
        n_steps = sched.n_steps
        s_f = selection_matrix(ref.step_index[:n], ref.in_ssp[:n], k, 1, n_steps - 2)
        df_lb, df_ub = df_bounds(cfg, sched, k, frame, feet, phase, liftoff)
        sol = self.mpc.solve(
            frame.rows_to_local(xi),
            frame.rows_to_local(ref.cp_ref_xy),
            zmp_ref_l - half,
            zmp_ref_l + half,
            s_f,
            frame.rows_to_local(self._zmp_prev),
            df_lb,
            df_ub,
        )
        if not sol.found:  # counted by status; the lab and the reports show it
            self.failure_counts[sol.status] = self.failure_counts.get(sol.status, 0) + 1
        limits = _mpc_limits(
            cfg, sched, k if self._has_df else -1, frame, sol, zmp_ref_l[0], half, df_lb, df_ub
        )
        sol = sol._replace(
            zmp_xy=frame.rows_to_world(sol.zmp_xy),
            df_xy=frame.rows_to_world(sol.df_xy),
            cp_pred_xy=frame.rows_to_world(sol.cp_pred_xy),
        )
        self._zmp_prev = sol.zmp_xy[0].copy()
        # The tick interpolates between the first two samples: keep them as floats
        # (x0, y0, x1, y1), the first two rows of each C-ordered (n, 2) array.
        p, z, r = sol.zmp_xy, ref.zmp_ref_xy, ref.cp_ref_xy
        first = (
            tuple(p[:2].ravel().tolist()),
            tuple(z[:2].ravel().tolist()),
            tuple(r[:2].ravel().tolist()),
        )
        box = frame.box_extent_world(cfg.zmp_half_x_m, cfg.zmp_half_y_m)
        return MpcPlan(sol, ref, t, frame, first, box, limits)  # type: ignore[arg-type]


def _mpc_limits(
    cfg: WalkingConfig,
    sched: StepSchedule,
    k: int,
    frame: SupportFrame,
    sol: MpcSolution,
    zmp_ref0: np.ndarray,
    half: np.ndarray,
    df_lb: np.ndarray,
    df_ub: np.ndarray,
) -> tuple[str, ...]:
    """The bounds P₀ and ΔF₁ of a solve (still in the support frame) sit on; ΔF₁'s only
    for a step ``k`` of the schedule (k = -1: no ΔF in this MPC)."""
    p0 = tuple(sol.zmp_xy[0].tolist())
    lo, hi = (zmp_ref0 - half).tolist(), (zmp_ref0 + half).tolist()
    out = on_box("zmp", p0, (lo[0], lo[1]), (hi[0], hi[1]))
    if 0 <= k < sched.n_steps:
        planned_x, _ = frame.to_local(*sched.landing_xy(k))
        support_x, _ = frame.to_local(*sched.step(k).support_xy)
        reach = cfg.max_step_x_m
        reach_x = (support_x - reach - planned_x, support_x + reach - planned_x)
        df1 = tuple(sol.df_xy[0].tolist())
        lb, ub = df_lb[0].tolist(), df_ub[0].tolist()
        out += on_box("df", df1, (lb[0], lb[1]), (ub[0], ub[1]), reach_x)
    return out
