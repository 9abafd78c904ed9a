"""Print what the proposed pipeline does during a push on step 4 (docs/fidelity.md).

Usage: python docs/fidelity_trace.py METHOD FORCE_N THETA_DEG REMAINING [SECTION.FIELD=VALUE ...]
e.g.   python docs/fidelity_trace.py proposed 300 60 0.7 stepping.step_half_width_xy_m=0.2,0.08

Every 20 ms of step 4: the CP error, the MPC's ΔF₁, the desired ZMP relative to its
reference, the stepping QP's step and T_ssp; then the landings of steps 3-6.
"""

from __future__ import annotations

import dataclasses
import sys

from app.core.overrides import parse_overrides
from app.core.pushes import Push
from app.core.session import Session, SessionConfig, paper_push_start_s


def main(argv: list[str]) -> None:
    method, force, theta, remaining = argv[0], float(argv[1]), float(argv[2]), float(argv[3])
    base = SessionConfig(method=method, overrides=parse_overrides(argv[4:]))
    t0 = paper_push_start_s(base, remaining)
    s = Session(dataclasses.replace(base, pushes=(Push(force, theta, t0, 0.2),)))
    for i in range(int(7.2 / s.sim.dt_s)):
        s.tick()
        tel = s.telemetry
        if tel is not None and tel.step_index == 4 and s.time_s > t0 - 0.05 and i % 40 == 0:
            ex, ey = (tel.cp_xy - tel.cp_ref_xy).tolist()
            dfx, dfy = tel.df_xy[0].tolist()
            zx, zy = (tel.zmp_des_xy - tel.zmp_ref_xy).tolist()
            f = "-" if tel.f_opt_xy is None else f"({tel.f_opt_xy[0]:+.3f},{tel.f_opt_xy[1]:+.3f})"
            t = "-" if tel.t_ssp_opt_s is None else f"{tel.t_ssp_opt_s:.3f}"
            print(
                f"t={s.time_s:.3f} {tel.phase:7s} cp_err=({ex:+.3f},{ey:+.3f}) "
                f"dF1=({dfx:+.3f},{dfy:+.3f}) zmp-ref=({zx:+.3f},{zy:+.3f}) F_opt={f} T={t}"
            )
        if s.sim.fallen:
            print(f"fell at {s.time_s:.3f} s: {s.sim.fall_reason}")
            break
    for st in s.steps_report()[3:7]:
        print(st["index"], st["support"], f"T_ssp {st['t_ssp_s']:.3f}", "landed", st["landed_xy"])


if __name__ == "__main__":
    main(sys.argv[1:])
