"""Markdown tables of a `pushlab sweep` output (results.json) for docs/disturbance-polygons.md:
per timing case, the endured impulse per direction and the DP area of each controller, and the
comparisons.

Usage: python docs/dp_tables.py DIR
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def load(path: str) -> dict:
    return json.loads((Path(path) / "results.json").read_text())


def main(argv: list[str]) -> None:
    res = load(argv[0])
    cases = list(dict.fromkeys(d["case"] for d in res["directions"]))
    dirs = sorted({d["direction_deg"] for d in res["directions"]})
    for case in cases:
        print(f"**{case}** — largest endured impulse [N s] by push direction θ [deg]\n")
        head = " | ".join(f"{d:g}" for d in dirs)
        print(f"| controller | {head} | DP area [(N s)²] |")
        print("|---|" + "---:|" * (len(dirs) + 1))
        for a in res["areas"]:
            if a["case"] != case:
                continue
            v = a["variant"]
            cells = " | ".join(
                f"{r['impulse_ns']:.1f}" + ("*" if r["non_monotonic"] else "")
                for r in sorted(
                    (d for d in res["directions"] if d["variant"] == v and d["case"] == case),
                    key=lambda d: d["direction_deg"],
                )
            )
            print(f"| {v} | {cells} | {a['area_ns2']:.0f} |")
        print()
    for c in res["comparisons"]:
        pct = "n/a" if c["percent_larger"] is None else f"{c['percent_larger']:+.1f} %"
        print(f"- {c['case']}: {c['a']} vs {c['b']}: {pct}")
    run = res["run"]
    print(
        f"\n{run['trials_run']} trials in {run['wall_s']:.0f} s wall on {run['engine']} "
        f"x{run['workers']} ({run['trials_per_s']:.2f} trials/s; load average at the end "
        f"{run.get('load_avg_1min_at_end', float('nan')):.1f}); * = flagged non-monotonic"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
