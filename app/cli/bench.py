"""`pushlab bench`: per-tick costs, or (--lab / --sweep / --soak) the lab, batch throughput or a
soak, each measured by its module in app/bench/."""

from __future__ import annotations

import argparse
from typing import Any

from app.bench.soak import add_soak_args
from app.bench.ticks import run_bench
from app.cli.args import default_arg, method_name


def method_name_or_flipped(name: str) -> str:
    return name if name == "dsp-flipped" else method_name(name)


def cmd_bench(args: argparse.Namespace) -> int:
    if args.soak:
        from app.bench.soak import run_soak_bench, soak_config_from

        print(run_soak_bench(soak_config_from(args)))
        return 0
    if args.lab:
        from app.bench.live_lab import run_lab_bench

        print(
            run_lab_bench(
                seconds=args.lab_seconds,
                whatif=args.whatif,
                whatif_nice=args.whatif_nice,
                wholebody_hz=args.lab_wholebody_hz,
                browser_root_boost=args.lab_browser_root_boost,
            )
        )
        return 0
    if args.recording:
        from app.bench.recording_cost import run_recording_bench

        print(run_recording_bench(scenario=args.recording_scenario))
        return 0
    if args.sweep:
        from app.bench.sweep_throughput import run_sweep_bench

        print(run_sweep_bench())
        return 0
    print(run_bench(seconds=args.seconds))
    return 0


def add_bench_parser(sub: Any) -> None:
    from app.bench.live_lab import run_lab_bench

    bench = sub.add_parser("bench", help="measure per-tick costs, as ratios from one run")
    bench.add_argument(
        "--seconds",
        type=float,
        default=default_arg(run_bench, "seconds"),
        help="simulated seconds per item",
    )
    bench.add_argument(
        "--lab",
        action="store_true",
        help="instead: the live lab end to end (pushlab serve + one headless Chromium): "
        "real-time factor, lag of sim behind wall time, push latency (GUI and API)",
    )
    lab_s = default_arg(run_lab_bench, "seconds")
    bench.add_argument(
        "--lab-seconds",
        type=float,
        default=lab_s,
        help=f"--lab: wall seconds measured (default {lab_s:g})",
    )
    bench.add_argument(
        "--whatif",
        metavar="METHOD",
        type=method_name_or_flipped,
        help="--lab: every push also a what-if on this controller (a method, or dsp-flipped), "
        "chosen in the GUI's 'Compare with': the real-time factor and lag with it, and the time "
        "from the Push click / POST to the ghost's first frame",
    )
    bench.add_argument(
        "--whatif-nice",
        type=int,
        default=None,
        metavar="N",
        help="--lab --whatif: `pushlab serve --whatif-nice N` (default: serve's)",
    )
    bench.add_argument(
        "--lab-wholebody-hz",
        type=float,
        default=None,
        metavar="HZ",
        help="--lab: `pushlab serve --wholebody-hz HZ` (default: serve's)",
    )
    bench.add_argument(
        "--lab-browser-root-boost",
        action="store_true",
        help="--lab, run as root: let Chromium raise its display threads to nice -8, above the "
        "lab's loop (its default as root; an ordinary user's Chromium cannot, so by default the "
        "bench starts it without CAP_SYS_NICE)",
    )
    bench.add_argument(
        "--sweep",
        action="store_true",
        help="instead: batch trials per second from t = 0 vs forked from the pre-push "
        "history, on 1 and 2 workers (speedup and parallel efficiency)",
    )
    bench.add_argument(
        "--recording",
        action="store_true",
        help="instead: what a .rrd recording costs per control tick (with / without, one "
        "run, interleaved) and its size per minute of sim time",
    )
    bench.add_argument(
        "--recording-scenario",
        default="paper-fig3a",
        help="--recording: the episode recorded (default paper-fig3a)",
    )
    add_soak_args(bench)
    bench.set_defaults(func=cmd_bench)
