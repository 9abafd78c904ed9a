"""Which limits bind: the names of the bounds a solution sits on, for the per-trial log that
says what stopped a method (docs/fidelity.md, issue 12).

Computed where the solution and its bounds meet, in the support frame they are built in:
the balance MPC's (once per solve, 50 Hz) and the stepping QP's (each whole-body tick of a
single support). The names:

- ``zmp_x`` / ``zmp_y``: the MPC's first ZMP P₀ on its box (the ankle strategy used up);
- ``df_x`` / ``df_y``: ΔF₁ on its bounds, ``df_x_reach`` when the sagittal bound is the leg
  reach (``max_step_x_m`` from the support foot) rather than ``df_half_x_m``;
- ``step_x`` / ``step_y``: the stepping QP's landing U on its box, ``step_x_reach`` when
  that bound is the leg reach;
- ``offset_x`` / ``offset_y``: the CP offset b on its box;
- ``t_ssp_min`` / ``t_ssp_max``: T_ssp at its range, ``t_ssp_now`` at "not before now";
- ``stepping_relaxed``: eq. 7 was infeasible with b's box and was solved without it;
  ``stepping_failed``: not even then (the fallback: nominal step and time).
"""

from __future__ import annotations

# A value this close to its bound is on it. The solvers' tolerances are far below (piqp's
# 1e-9 scaled); a millimetre or a tenth of a millisecond off the bound is not binding.
AT_BOUND_M = 1e-4
AT_BOUND_S = 1e-4


def on_box(
    name: str,
    value: tuple[float, float],
    lb: tuple[float, float],
    ub: tuple[float, float],
    reach_x: tuple[float, float] | None = None,
) -> tuple[str, ...]:
    """``name_x`` / ``name_y`` for the axes where ``value`` sits on [lb, ub]; with
    ``reach_x`` (the leg reach's interval on x) also ``name_x_reach`` when the bound it sits
    on is the reach's."""
    out: list[str] = []
    for axis, v, lo, hi in (("x", value[0], lb[0], ub[0]), ("y", value[1], lb[1], ub[1])):
        at_lo, at_hi = v - lo <= AT_BOUND_M, hi - v <= AT_BOUND_M
        if not (at_lo or at_hi):
            continue
        out.append(f"{name}_{axis}")
        if axis == "x" and reach_x is not None:
            bound = lo if at_lo else hi
            edge = reach_x[0] if at_lo else reach_x[1]
            if abs(bound - edge) <= AT_BOUND_M:
                out.append(f"{name}_x_reach")
    return tuple(out)


def on_timing(t_ssp_s: float, t_now_s: float, t_min_s: float, t_max_s: float) -> tuple[str, ...]:
    """``t_ssp_now`` / ``t_ssp_min`` / ``t_ssp_max`` when T_ssp sits on that bound (the
    lower one is "now" once the swing has run longer than t_min_s)."""
    if t_ssp_s - t_min_s <= AT_BOUND_S and t_now_s <= t_min_s:
        return ("t_ssp_min",)
    if t_ssp_s - t_now_s <= AT_BOUND_S and t_now_s > t_min_s:
        return ("t_ssp_now",)
    if t_max_s - t_ssp_s <= AT_BOUND_S:
        return ("t_ssp_max",)
    return ()
