"""What each lab episode leaves behind, measured in-process with the real lab (issue 13).

Usage: .venv/bin/python docs/soak/episode_memory.py [--episodes 40] [--warmup 10]
       [--sim-s 3] [--no-record] [--arenas 2] [--frames 25] [--top 15] [--json out.json]

A paused `Lab` (the real loop thread, commands as the API sends them) is driven episode by
episode the way `pushlab bench --soak`'s user drives the server: a random method (sometimes
switched "now", which is a reset), a random push, sometimes a walking velocity, `--sim-s` of
sim time stepped with StepCommand, then a reset. After each reset, with the loop idle
(paused) and a full `gc.collect()`, it reads:

- the resident set (RSS) and, from glibc's mallinfo2, the bytes malloc holds in use and free
  (summed over all arenas) — free bytes held are fragmentation, not live memory;
- tracemalloc's traced Python heap (started after the warm-up, `--frames` deep);
- gc.get_objects() counts by type.

At the end: the growth per episode of each (least-squares over the episodes after the
warm-up, with its standard error), the object types whose count grew, and tracemalloc's
`compare_to` between the first and last post-warm-up snapshots, by traceback, for the
allocation sites that grew. RSS minus what malloc and Python hold is native memory outside
glibc's malloc: rerun's Rust allocator (mimalloc), MuJoCo's mmaps, thread stacks.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import gc
import json
import random
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from app.bench.process_stats import MEMORY_KINDS, process_sample, resident_by_kind  # noqa: E402
from app.lab import malloc  # noqa: E402

METHODS = ("proposed", "proposed-code", "krause", "instant-cp", "zmp-mpc", "fixed")


class _Mallinfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


def mallinfo() -> dict[str, float]:
    """glibc's heap, all arenas [MB]: in_use (allocated, incl. mmapped chunks), free (held by
    malloc, not returned to the OS), mmapped (large chunks, given back when freed)."""
    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = _Mallinfo2
    m = libc.mallinfo2()
    mb = 1.0 / 2**20
    return {
        "in_use": (m.uordblks + m.hblkhd) * mb,
        "free": m.fordblks * mb,
        "mmapped": m.hblkhd * mb,
        "heap": m.arena * mb,
    }


def type_counts() -> collections.Counter[str]:
    """Objects the cyclic GC tracks, by type. The lab freezes its heap at every reset
    (gc.freeze, app/lab/loop.py settle_heap) and gc.get_objects() skips frozen objects, so this
    unfreezes, counts and freezes again, as the reset does (the lab is paused and idle)."""
    gc.unfreeze()
    gc.collect()
    counts: collections.Counter[str] = collections.Counter()
    for obj in gc.get_objects():
        t = type(obj)
        counts[f"{t.__module__}.{t.__qualname__}"] += 1
        if isinstance(obj, dict):  # dicts also by their first keys, to tell them apart
            keys = sorted(map(str, list(obj)[:200]))[:4]
            counts[f"  dict with keys {keys}{'...' if len(obj) > 4 else ''}"] += 1
    gc.freeze()
    return counts


def largest_containers(n: int) -> list[tuple[int, str]]:
    """The n largest dicts / lists / sets / tuples the GC tracks (frozen ones too), each
    with a hint of what refers to it."""
    gc.unfreeze()
    objs = [o for o in gc.get_objects() if isinstance(o, dict | list | set | tuple)]
    big = sorted(objs, key=sys.getsizeof, reverse=True)[:n]
    out = []
    for o in big:
        owners = [type(r).__qualname__ for r in gc.get_referrers(o) if r is not objs][:3]
        head = repr(next(iter(o)))[:60] if len(o) else ""
        out.append((sys.getsizeof(o), f"{type(o).__name__} of {len(o)} (first {head}; "
                    f"referred to by {', '.join(owners)})"))  # fmt: skip
    del objs, big
    gc.freeze()
    return out


def fit(y: list[float]) -> tuple[float, float]:
    """Least-squares slope of y against its index, and its standard error."""
    x = np.arange(len(y), dtype=float)
    yy = np.asarray(y, dtype=float)
    if len(y) < 3:
        return float("nan"), float("nan")
    a, b = np.polyfit(x, yy, 1)
    resid = yy - (a * x + b)
    se = float(np.sqrt(resid @ resid / (len(y) - 2) / ((x - x.mean()) @ (x - x.mean()))))
    return float(a), se


class Driver:
    """A started, paused lab and the soak user's episode, command by command."""

    def __init__(self, tmp: Path, record: bool, seed: int) -> None:
        from app.lab.commands import PlayCommand
        from app.lab.config import LabConfig
        from app.lab.loop import Lab

        cfg = LabConfig(
            recordings_dir=str(tmp / "rec"),
            record=record,
            max_recordings=20,  # retention runs, as in the soak
            max_commands_per_s=1e6,
            max_pushes_per_s=1e6,
            max_resets_per_s=1e6,
        )
        self.lab = Lab(cfg)
        self.lab.submit(PlayCommand(False))
        self.lab.start()
        self.rng = random.Random(seed)

    def submit(self, command: Any) -> dict[str, Any]:
        ticket = self.lab.submit(command, source="probe")
        if not ticket.wait(60.0):
            raise RuntimeError(f"{command} not applied in 60 s")
        return ticket.result if ticket.error is None else {"error": ticket.error}

    def run(self, seconds: float) -> None:
        from app.lab.drive import run_paused

        run_paused(self.lab, seconds, timeout_s=300.0, source="probe")

    def episode(self, sim_s: float) -> dict[str, Any]:
        from app.lab.commands import ConfigCommand, PushCommand, ResetCommand, WalkCommand

        r = self.rng
        if r.random() < 0.5:
            self.submit(ConfigCommand(method=r.choice(METHODS), dsp_scaler=r.random() < 0.5))
        if r.random() < 0.4:
            self.submit(WalkCommand("velocity", vx_mps=r.uniform(-0.1, 0.2)))
        self.run(0.5 * sim_s)
        self.submit(
            PushCommand(
                r.uniform(50.0, 400.0),
                r.uniform(0.0, 360.0),
                r.uniform(0.1, 0.3),
                timing=r.choice(("now", "ssp")),
                remaining_fraction=r.uniform(0.2, 0.9),
            )
        )
        self.run(0.5 * sim_s)
        state = self.lab.state()
        self.submit(ResetCommand("probe"))
        return {
            "method": state["settings"]["method"],
            "fallen": state["fallen"],
            "mpc_failures": state["mpc_failures"],
        }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--sim-s", type=float, default=3.0)
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--arenas", type=int, default=2, help="0: glibc's default")
    p.add_argument("--frames", type=int, default=25)
    p.add_argument("--top", type=int, default=15)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None)
    p.add_argument(
        "--release-arrow",
        action="store_true",
        help="after each reset, pyarrow.default_memory_pool().release_unused() (an experiment)",
    )
    p.add_argument(
        "--no-trace",
        action="store_true",
        help="no tracemalloc (its own bookkeeping is malloc'd: it adds to RSS as traces grow)",
    )
    args = p.parse_args(argv)
    if args.arenas:
        malloc.limit_arenas(args.arenas)
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="pushlab-episode-memory-"))
    drv = Driver(tmp, record=not args.no_record, seed=args.seed)
    try:
        import pyarrow

        arrow_pool: Any = pyarrow.default_memory_pool()
    except ImportError:
        arrow_pool = None
    rows: list[dict[str, Any]] = []
    snaps: list[tracemalloc.Snapshot] = []
    counts0: collections.Counter[str] | None = None
    counts1: collections.Counter[str] | None = None
    t_start = time.perf_counter()
    try:
        for k in range(args.episodes):
            if k == args.warmup and not args.no_trace:
                tracemalloc.start(args.frames)
            what = drv.episode(args.sim_s)
            if args.release_arrow and arrow_pool is not None:
                arrow_pool.release_unused()
            gc.collect()
            row: dict[str, Any] = {"episode": drv.lab.state()["episode"], **what}
            proc = process_sample()
            row.update(rss=proc.rss_mb, threads=proc.threads, fds=proc.fds)
            row.update({f"malloc_{k2}": v for k2, v in mallinfo().items()})
            row.update(resident_by_kind())
            row["arrow"] = arrow_pool.bytes_allocated() / 2**20 if arrow_pool else 0.0
            row["traced"] = tracemalloc.get_traced_memory()[0] / 2**20 if k >= args.warmup else 0
            rows.append(row)
            if k == args.warmup or k == args.episodes - 1:
                if tracemalloc.is_tracing():
                    snaps.append(tracemalloc.take_snapshot())
                if k == args.warmup:
                    counts0 = type_counts()
                else:
                    counts1 = type_counts()
            print(
                f"ep {row['episode']:3d}: RSS {row['rss']:7.1f}  malloc in use "
                f"{row['malloc_in_use']:6.1f}  arrow pool {row['arrow']:5.2f}  traced "
                f"{row['traced']:6.2f}  threads {row['threads']} fds {row['fds']}  resident by "
                "kind " + " ".join(f"{row[kind]:.1f}" for kind in MEMORY_KINDS) + f"  ({what})",
                flush=True,
            )
    finally:
        drv.lab.stop()
    wall = time.perf_counter() - t_start
    late = rows[args.warmup :]
    n = len(late)
    print(
        f"\n{n} episodes after {args.warmup} of warm-up ({args.sim_s:g} s sim each, record "
        f"{'off' if args.no_record else 'on'}, arenas {args.arenas or 'default'}), {wall:.0f} s"
    )
    print("growth per episode, least squares over the episodes after the warm-up (± SE):")
    for key in ("rss", "malloc_in_use", "malloc_free", "arrow", "traced", *MEMORY_KINDS):
        a, se = fit([r[key] for r in late])
        d = late[-1][key] - late[0][key]
        print(f"  {1e3 * a:+8.1f} ± {1e3 * se:5.1f} kB/episode ({d:+6.2f} MB in all): {key}")
    print(f"  threads {late[0]['threads']} -> {late[-1]['threads']}, fds {late[0]['fds']} -> "
          f"{late[-1]['fds']}")  # fmt: skip
    if counts0 is not None and counts1 is not None:
        grew = [(t, counts1[t] - counts0[t]) for t in counts1 if counts1[t] > counts0[t]]
        grew.sort(key=lambda x: -x[1])
        print(f"gc objects: {sum(counts0.values())} -> {sum(counts1.values())}; types that grew:")
        for t, d in grew[: args.top]:
            print(f"  {d:+6d} {t} ({counts1[t]})")
    if len(snaps) == 2:
        filt = [
            tracemalloc.Filter(False, tracemalloc.__file__),
            tracemalloc.Filter(False, "<frozen importlib._bootstrap*"),
            tracemalloc.Filter(False, __file__),  # this probe's own rows and counts
        ]
        a_s, b_s = (s.filter_traces(filt) for s in snaps)
        stats = b_s.compare_to(a_s, "traceback")
        total = sum(s.size_diff for s in stats)
        print(f"\ntracemalloc, episode {late[0]['episode']} -> {late[-1]['episode']}: "
              f"{total / 1024:+.1f} kB net; sites that grew most (by traceback):")  # fmt: skip
        for s in sorted(stats, key=lambda s: -s.size_diff)[: args.top]:
            if s.size_diff <= 0:
                break
            print(f"  {s.size_diff / 1024:+8.1f} kB {s.count_diff:+6d} blocks")
            for line in s.traceback.format(limit=6, most_recent_first=True)[:12]:
                print("      " + line.strip())
    print("largest containers alive at the end (sys.getsizeof, GC-tracked objects):")
    for size, desc in largest_containers(5):
        print(f"  {size / 1024:8.1f} kB {desc}")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": vars(args), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
