"""One recorder sample of the telemetry: the row the .rrd's plots are made of.

Apart from app/core/recorder.py because a what-if's ghost samples in a forked process that
never writes a recording (app/lab/whatif_worker.py): importing rerun there cost the ghost's
first frame 0.6-1.1 s.
"""

from __future__ import annotations

import math

from controller.telemetry import Telemetry

SAMPLE_COLUMNS = (
    "time_s",
    "cp_x", "cp_y", "cp_ref_x", "cp_ref_y", "com_x", "com_y",
    "zmp_des_x", "zmp_des_y", "zmp_ref_x", "zmp_ref_y", "zmp_meas_x", "zmp_meas_y",
    "zmp_lb_x", "zmp_lb_y", "zmp_ub_x", "zmp_ub_y",
    "df1_x", "df1_y", "f_opt_x", "f_opt_y", "f_fix_x", "f_fix_y", "f_des_x", "f_des_y",
    "dsp_S_x", "dsp_S_y",
    "t_ssp_opt_s", "dsp_s", "ssp_flag", "mpc_solve_s", "stepping_solve_s", "step_index",
    "tick_mean_s", "tick_max_s",
)  # fmt: skip
COLUMN_INDEX = {name: i for i, name in enumerate(SAMPLE_COLUMNS)}
_NAN2 = (math.nan, math.nan)


def sample(tel: Telemetry) -> tuple[float, ...]:
    """One sample in SAMPLE_COLUMNS order but the last two (the loop's tick timing).
    `.tolist()` + one tuple is ~2× faster than numpy writes."""
    f_opt, f_fix, f_des, t_ssp = tel.f_opt_xy, tel.f_fix_xy, tel.f_des_xy, tel.t_ssp_opt_s
    return (
        tel.time_s,
        *tel.cp_xy.tolist(), *tel.cp_ref_xy.tolist(), *tel.com_xy.tolist(),
        *tel.zmp_des_xy.tolist(), *tel.zmp_ref_xy.tolist(), *tel.zmp_meas_xy.tolist(),
        *tel.zmp_lb_xy.tolist(), *tel.zmp_ub_xy.tolist(), *tel.df_xy[0].tolist(),
        *(_NAN2 if f_opt is None else f_opt.tolist()),
        *(_NAN2 if f_fix is None else f_fix.tolist()),
        *(_NAN2 if f_des is None else f_des.tolist()),
        *tel.dsp_S.tolist(),
        math.nan if t_ssp is None else t_ssp,
        tel.dsp_s, tel.phase == "ssp", tel.mpc_solve_time_s, tel.stepping_solve_time_s,
        tel.step_index,
    )  # fmt: skip


def telemetry_row(tel: Telemetry) -> tuple[float, ...]:
    """One recorder sample of `tel` (what `log_tick` buffers), for a run recorded elsewhere:
    a what-if's ghost samples in its own process and is logged with `log_ghost` (its ticks
    untimed)."""
    return (*sample(tel), math.nan, math.nan)
