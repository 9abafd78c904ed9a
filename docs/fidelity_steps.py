"""Per step of the paper's Fig. 3(a) episode: the landing against its plan, T_ssp, the CP
error, ΔF₁, the stepping QP's F_opt and the limits that held a solution on its bound
(docs/fidelity.md, "one back step here, two in the paper").

Usage: python docs/fidelity_steps.py [METHOD [FORCE_N [THETA_DEG REMAINING]]] [SECTION.FIELD=VALUE]
e.g.   python docs/fidelity_steps.py proposed 375
       python docs/fidelity_steps.py krause 534 60 0.7   (a 0.2 s push toward θ at 70 % left)
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from app.core.overrides import parse_overrides
from app.core.session import Session, SessionConfig, paper_push_start_s, scenario_pushes


def main(argv: list[str]) -> None:
    args = [a for a in argv if "=" not in a]
    method = args[0] if args else "proposed"
    overrides = parse_overrides([a for a in argv if "=" in a])
    # A push of your own: on the in-place walk, as the sweeps push it (app/batch/trials.py).
    scenario = "walk-in-place" if len(args) > 3 else "paper-fig3a"
    base = SessionConfig(scenario=scenario, method=method, overrides=overrides)
    pushes = scenario_pushes("paper-fig3a", dataclasses.replace(base, scenario="paper-fig3a"))
    if len(args) > 1:
        pushes = (dataclasses.replace(pushes[0], force_n=float(args[1])),)
    if len(args) > 3:
        theta, remaining = float(args[2]), float(args[3])
        start = paper_push_start_s(base, remaining)
        pushes = (dataclasses.replace(pushes[0], direction_deg=theta, start_s=start),)
    s = Session(dataclasses.replace(base, pushes=pushes))
    per: dict[int, dict] = {}
    for _ in range(int(9.2 / s.sim.dt_s)):
        s.tick()
        tel = s.telemetry
        if tel is None or not 3 <= tel.step_index <= 7:
            continue
        d = per.setdefault(tel.step_index, {"t": [], "err": [], "df": [], "f": [], "lim": {}})
        d["t"].append(tel.time_s)
        d["err"].append(float(tel.cp_xy[0] - tel.cp_ref_xy[0]))
        d["df"].append(float(tel.df_xy[0, 0]))
        if tel.f_opt_xy is not None:
            d["f"].append(float(tel.f_opt_xy[0]))
        for name in tel.limits:
            d["lim"][name] = d["lim"].get(name, 0) + 1
        if s.sim.fallen:
            print(f"fell at {s.time_s:.3f} s: {s.sim.fall_reason}")
            break
    steps = {st["index"]: st for st in s.steps_report()}
    p = pushes[0]
    print(f"{method}, {p.force_n:g} N x {p.duration_s:g} s at {p.start_s:.2f} s")
    for k, d in sorted(per.items()):
        st = steps.get(k, {})
        landed, plan = st.get("landed_xy", [np.nan])[0], st.get("planned_xy", [np.nan])[0]
        e = 100 * np.array(d["err"])
        f = f"F_opt x {min(d['f']):+.3f}..{max(d['f']):+.3f}" if d["f"] else "F_opt -"
        print(
            f"step {k} ({st.get('support')} support) t {d['t'][0]:.2f}-{d['t'][-1]:.2f} s: "
            f"landed x {landed:+.3f} (plan {plan:+.3f}) "
            f"T_ssp {st.get('t_ssp_s', np.nan):.3f}  CP err x [cm] start {e[0]:+.1f} worst "
            f"{e[np.argmax(abs(e))]:+.1f} end {e[-1]:+.1f}  dF1 x [cm] {100 * min(d['df']):+.1f}.."
            f"{100 * max(d['df']):+.1f}  {f}  limits (whole-body ticks) {d['lim'] or '-'}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
