"""The ablation table of docs/fidelity.md from `pushlab sweep` outputs (results.json).

Usage: python docs/ablation_table.py BASELINE_DIR NAME=DIR [NAME=DIR ...]

For every (variant, case) of each sweep: its DP area, the change against the same method and
case in BASELINE_DIR, and the limits that bound in the trials bracketing each direction's
answer (the strongest push endured, the weakest that felled the robot): for each limit the
number of directions where it held a solution on its bound for at least 20 ms.
Then, per case, the baseline's own limit counts by method.
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

MIN_BOUND_S = 0.02  # a limit that held less than one MPC period is not counted


def load(path: Path) -> dict:
    return json.loads((path / "results.json").read_text())


def method_of(variant: str) -> str:
    """The variant without its nominal DSP ("proposed +DSP Tdsp=0.3s" -> "proposed +DSP"):
    a sweep of one T_dsp matches the baseline's row of that T_dsp's method and scaler."""
    return variant.split(" Tdsp=")[0]


def limit_counts(res: dict, variant: str, case: str, key: str) -> Counter[str]:
    out: Counter[str] = Counter()
    for d in res["directions"]:
        if d["variant"] == variant and d["case"] == case and d.get(key):
            out.update(n for n, s in d[key].items() if s >= MIN_BOUND_S)
    return out


def fmt(c: Counter[str]) -> str:
    return ", ".join(f"{n} {k}" for n, k in sorted(c.items(), key=lambda kv: -kv[1])) or "—"


def limit_table(base: dict, log: str, window: str) -> None:
    """Per case and method, the limits on their bound >= 20 ms in `log` ("limits_bound_s"
    or "limits_bound_pushed_step_s") of the two trials bracketing each direction's answer."""
    print()
    print(f"Limits on their bound ≥ 20 ms {window}: in how many directions (baseline):")
    print()
    print("| case | method | strongest push endured | weakest push that felled it |")
    print("|---|---|---|---|")
    for a in base["areas"]:
        v, case = a["variant"], a["case"]
        endured = limit_counts(base, v, case, f"{log}_at_answer")
        fell = limit_counts(base, v, case, f"{log}_first_fall_above")
        print(f"| {case} | {v} | {fmt(endured)} | {fmt(fell)} |")


def main(argv: list[str]) -> None:
    base = load(Path(argv[0]))
    # The baseline's rows at the default nominal DSP (0.3 s) when it sweeps several.
    base_area = {
        (method_of(a["variant"]), a["case"]): a["area_ns2"]
        for a in base["areas"]
        if "Tdsp=" not in a["variant"] or "Tdsp=0.3s" in a["variant"]
    }
    print("| sweep | variant | case | DP area [(N s)²] | vs baseline | wall [s] |")
    print("|---|---|---|---:|---:|---:|")
    for item in argv[1:]:
        name, path = item.split("=", 1)
        res = load(Path(path))
        wall = res["run"].get("wall_s", float("nan"))
        for a in res["areas"]:
            ref = base_area.get((method_of(a["variant"]), a["case"]))
            change = "—" if not ref else f"{100.0 * (a['area_ns2'] / ref - 1.0):+.1f} %"
            print(
                f"| {name} | {a['variant']} | {a['case']} | {a['area_ns2']:.0f} | {change} "
                f"| {wall:.0f} |"
            )
    limit_table(base, "limits_bound_s", "after the push")
    if any("limits_bound_pushed_step_s_at_answer" in d for d in base["directions"]):
        # (a baseline swept before the pushed step's log existed has only the first)
        limit_table(base, "limits_bound_pushed_step_s", "in the pushed step (to its landing)")


if __name__ == "__main__":
    main(sys.argv[1:])
