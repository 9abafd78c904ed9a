"""The sweep's outputs: results.json, results.csv (every episode), one polar disturbance-polygon
figure per timing case (PNG, SVG) and the table `pushlab sweep` prints."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from app.batch.polygons import plot_polygons
from app.batch.sweep import SweepResult, case_label


def write_outputs(result: SweepResult, out_dir: Path) -> list[Path]:
    """results.json, results.csv (every episode) and one polar DP figure per timing case."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "results.json", out_dir / "results.csv"]
    paths[0].write_text(json.dumps(result.to_dict(), indent=1) + "\n")
    with paths[1].open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(result.episodes[0]) if result.episodes else [])
        writer.writeheader()
        # A dict column (the limits bound) as compact JSON: one cell, readable back.
        writer.writerows(
            {k: json.dumps(v, sort_keys=True) if isinstance(v, dict) else v for k, v in e.items()}
            for e in result.episodes
        )
    for r in result.config.remaining_fractions:
        case = case_label(r)
        polys: dict[str, tuple[list[float], list[float]]] = {}
        flagged: dict[str, list[float]] = {}
        for d in result.directions:
            if d["case"] != case:
                continue
            dirs, imps = polys.setdefault(d["variant"], ([], []))
            dirs.append(d["direction_deg"])
            imps.append(d["impulse_ns"])
            if d["non_monotonic"]:
                flagged.setdefault(d["variant"], []).append(d["direction_deg"])
        stem = out_dir / f"dp_{round(100 * r)}pct_left"
        paths += plot_polygons(f"Disturbance polygons, {case}", polys, flagged, stem)
    return paths


def format_table(result: SweepResult) -> str:
    lines = [f"{'case':<10} {'controller':<28} {'DP area [(N s)^2]':>18}  flagged θ [deg]"]
    for a in result.areas:
        flags = ", ".join(f"{d:g}" for d in a["non_monotonic_directions"]) or "-"
        cap = f"  (at cap: {', '.join(f'{d:g}' for d in a['at_cap_directions'])})"
        lines.append(
            f"{a['case']:<10} {a['variant']:<28} {a['area_ns2']:>18.1f}  {flags}"
            + (cap if a["at_cap_directions"] else "")
        )
    # The endured push per direction in both of the field's units: impulse and Δv.
    form = result.config.push_form
    lines.append(f"endured per direction ({form.label()}): θ [deg] impulse [N s] / Δv [m/s]")
    keys = sorted({(d["case"], d["variant"]) for d in result.directions})
    for case, variant in keys:
        cells = [
            f"{d['direction_deg']:g}: {d['impulse_ns']:.1f}/{d['delta_v_mps']:.2f}"
            for d in result.directions
            if d["case"] == case and d["variant"] == variant
        ]
        lines.append(f"  {case:<10} {variant:<28} " + "  ".join(cells))
    for c in result.comparisons:
        pct = "n/a (zero area)" if c["percent_larger"] is None else f"{c['percent_larger']:+.1f} %"
        lines.append(f"{c['case']}: {c['a']} vs {c['b']}: {pct}")
    run = result.run
    if run:
        lines.append(
            f"{run['trials_run']} trials run, {run['trials_cached']} from cache, "
            f"{run['rounds']} rounds, {run['wall_s']:.0f} s on {run['engine']} x{run['workers']} "
            f"({run['trials_per_s']:.3f} trials = episodes per s)"
        )
        how = (
            f"forked from {run['histories_simulated']} simulated pre-push histories"
            if run["forked"]
            else "each simulated from t = 0 (--no-fork)"
        )
        lines.append(
            f"trials {how}; workers busy {100 * run['worker_utilization']:.0f} % of the time"
            f" (load average {run['load_avg_1min_at_end']:.1f})"
        )
    return "\n".join(lines)
