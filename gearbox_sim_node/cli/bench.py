"""``gearbox-sim bench``: the kernel's real-time factor and speed-up against scipy (:mod:`.bench_kernel`), the
offline sweep's wall time (``--sweep``), the kernel with every fault beside the healthy one (``--faults``), the
node beside the bare kernel (``--node``, :mod:`.bench_node`), the node's memory over a long recording
(``--soak MINUTES``, :mod:`.bench_soak`), or the condition monitor's cost per revolution (``--monitor``,
:mod:`.bench_monitor`)."""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from ..model.config import ConfigError
from ..studies.sweep import RECORD_PERIODS, SETTLE_PERIODS
from .common import add_config_args, config, json_text, print_json, print_result

HELP = "real-time factor and speed-up against scipy"
SWEEP_SPEEDS_RPM = (100.0, 10000.0, 200)  # --sweep: start, stop, number of steps


def add_arguments(p) -> None:
    add_config_args(p)
    p.add_argument("--json", action="store_true")
    p.add_argument("--speeds-rpm", type=str, default="1000,4000,8000")
    p.add_argument("--quick", action="store_true", help="shorter runs (less precise figures)")
    p.add_argument("--sweep", action="store_true",
                   help=f"time the offline {SWEEP_SPEEDS_RPM[2]}-step speed sweep {SWEEP_SPEEDS_RPM[0]:g}-"
                        f"{SWEEP_SPEEDS_RPM[1]:g} r/min ({SETTLE_PERIODS} settle + {RECORD_PERIODS} record periods)")
    p.add_argument("--node", action="store_true",
                   help="the ROS node's real-time factor (all topics to a subscriber, recording on) beside the "
                        "bare kernel's at 8000 r/min, and its pacing at real_time_factor 1")
    p.add_argument("--faults", action="store_true",
                   help="the kernel with every modelled fault active (both cracks, both spalls, both eccentricities, "
                        "wear on every bearing) beside the healthy kernel at 8000 r/min, alternating short windows")
    p.add_argument("--soak", type=float, default=None, metavar="MINUTES",
                   help="run the node MINUTES wall minutes at real_time_factor 0, recording (record_idle, zstd, "
                        "split at --max-bag-size-mb) with a subscriber to every topic, and report its RSS at minute "
                        "2 and at the end")
    p.add_argument("--max-bag-size-mb", type=float, default=None,
                   help="with --soak: the node's max_bag_size_mb (default: the node's default, in "
                        "msg_configs/gearbox_sim_node.yaml; 0: one file, no split)")
    p.add_argument("--keep-files", action="store_true",
                   help="with --soak: keep every part (default: finished parts are deleted as the run goes)")
    p.add_argument("--monitor", action="store_true",
                   help="the condition monitor's cost per pinion revolution and its real-time factor on simulated "
                        "gearbox/sensors messages at 1000, 3000, 6000 and 8000 r/min (target: 20x real time), then "
                        "gearbox-sim monitor on a 20x real-time stream at 6000 and 8000 r/min over DDS, then the "
                        "node's pacing at real_time_factor 1 with gearbox-sim monitor subscribed")
    p.add_argument("--classification", type=str, default=None, metavar="SUBSTEPS",
                   help="how the step moves the classification: the calibration's three pre-screen speed sweeps at "
                        "each of these comma-separated solver.substeps, against 4x finer and against the same step "
                        "on a later stretch (e.g. 5,8)")
    p.add_argument("--calibration", type=int, default=None, metavar="POINTS",
                   help="the calibration's throughput: the three pre-screen speed sweeps (3 cases x 80 speeds, "
                        "300 settle + 100 record periods) of POINTS points of its coarse grid, through its own task "
                        "runner on --workers local processes; prints points per minute and the minutes for 100 "
                        "points (e.g. 100)")
    p.add_argument("--workers", type=int, default=None,
                   help="with --calibration: local processes (default: all cores)")
    p.add_argument("--kernel-cpu", type=int, default=None,
                   help="with --node: the CPU both kernels are pinned to (default: the last CPU of this process; "
                        "-1: not pinned)")


def uses_ros(args) -> bool:
    return args.node or args.monitor or args.soak is not None


def run(args) -> int:
    if args.soak is not None:
        return _soak(args)
    if args.node:
        return _node(args)
    cfg = config(args)
    if args.monitor:
        from .bench_monitor import LIVE_SPEEDS_RPM, LIVE_WALL_S, monitor_bench, monitor_live_stream, monitor_pacing

        log = None if args.json else print
        live_s = LIVE_WALL_S / (2 if args.quick else 1)
        result = {"computation": monitor_bench(cfg, quick=args.quick, log=log),
                  "live_stream": [monitor_live_stream(cfg, speed, wall_s=live_s, log=log) for speed in LIVE_SPEEDS_RPM],
                  "node_pacing": monitor_pacing(wall_s=2.0 if args.quick else 4.0, log=log)}
        if args.json:
            print_json(result)
        return 0
    if args.sweep:
        return _sweep(cfg, args)
    if args.classification is not None:
        return _classification(args)
    if args.calibration is not None:
        return _calibration(args)
    if args.faults:
        from .bench_kernel import run_fault_bench

        result = run_fault_bench(cfg, quick=args.quick, log=None if args.json else print)
        if args.json:
            print_json(result)
        return 0
    from .bench_kernel import run_bench

    try:
        speeds = [float(s) for s in args.speeds_rpm.split(",") if s.strip()]
    except ValueError:
        speeds = []
    if not speeds or not all(math.isfinite(v) and v > 0 for v in speeds):
        raise ConfigError(f"--speeds-rpm: got {args.speeds_rpm!r}; accepted: comma-separated speeds in "
                          f"(0, {cfg['load']['max_speed_rpm']:g}] r/min")
    rows = run_bench(cfg, speeds, quick=args.quick, log=None if args.json else print)
    if args.json:
        print_json(rows)
    return 0


def _sweep(cfg: dict, args) -> int:
    from ..studies.sweep import make_spec, run_sweep

    spec = make_spec(cfg, "speed_rpm", np.linspace(*SWEEP_SPEEDS_RPM), None, SETTLE_PERIODS, RECORD_PERIODS)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_sweep(cfg, spec, Path(tmp) / "bench_sweep.mcap", progress=False)
        summary["total_wall_s"] = time.perf_counter() - t0  # including writing the recording
        summary["recording_bytes"] = (Path(tmp) / "bench_sweep.mcap").stat().st_size
    summary["out"] = None
    print_result(summary, args.json)
    return 0


def _classification(args) -> int:
    from ..model.config import SCHEMA
    from ..studies.calibrate import STEP_CHECK_REFINEMENT, step_classification

    lo, hi = SCHEMA["solver"]["substeps"].low, SCHEMA["solver"]["substeps"].high
    try:
        substeps = [int(v) for v in args.classification.split(",") if v.strip()]
    except ValueError:
        substeps = []
    if not substeps or not all(lo <= n and STEP_CHECK_REFINEMENT * n <= hi for n in substeps):
        raise ConfigError(f"--classification: got {args.classification!r}; accepted: comma-separated "
                          f"solver.substeps n with {lo} <= n and {STEP_CHECK_REFINEMENT} n <= {hi:g}")
    rows = step_classification(substeps, args.config, args.overrides, log=None if args.json else print)
    if args.json:
        print_json(rows)
        return 0
    for r in rows:
        print(f"substeps {r['substeps']}: alike at {r['finer_substeps']} substeps {r['alike_finer']}/"
              f"{r['compared_finer']} ({100 * r['alike_finer'] / r['compared_finer']:.1f} %); alike on the "
              f"later stretch {r['alike_later']}/{r['compared_later']} "
              f"({100 * r['alike_later'] / r['compared_later']:.1f} %)")
    return 0


def _calibration(args) -> int:
    """The calibration's pre-screen speed sweeps at ``args.calibration`` points, timed."""
    import os
    import sys

    from ..studies import calibrate as cal
    from ..studies import paper

    grid = cal.coarse_grid()
    if not 1 <= args.calibration <= len(grid):
        raise ConfigError(f"--calibration: got {args.calibration}; accepted: 1 to {len(grid)} points (the coarse "
                          f"grid's)")
    workers = args.workers if args.workers is not None else os.cpu_count() or 1
    if workers < 1:
        raise ConfigError(f"--workers: got {workers}; accepted: >= 1")
    # Points spread evenly over the grid's order (torque outermost), so that light and heavy loads both count.
    picked = [grid[int(i)] for i in np.round(np.linspace(0, len(grid) - 1, args.calibration))]
    tasks = [t for t in cal.prescreen_tasks(picked) if t.study in paper.SPEED_SWEEPS]
    base = cal.prescreen_overrides(args.overrides)
    with tempfile.TemporaryDirectory() as tmp:
        store = cal.TaskFile(Path(tmp) / "tasks.jsonl", cal.base_digest(args.config, base))
        t0 = time.perf_counter()
        cal.run_tasks(tasks, store, workers=workers, config_path=args.config, base_overrides=base,
                      progress=sys.stderr.isatty() and not args.json, desc="bench --calibration")
        wall = time.perf_counter() - t0
        task_s = sum(row["wall_s"] for row in store.done.values())
    n = len(picked)
    result = {"points": n, "tasks": len(tasks), "workers": workers, "substeps": cal.PRESCREEN_SUBSTEPS,
              "wall_s": wall, "points_per_minute": 60.0 * n / wall, "minutes_per_100_points": 100.0 * wall / n / 60.0,
              "task_seconds_per_point": task_s / n}
    if args.json:
        print_json(result)
        return 0
    print(f"{n} points x 3 speed sweeps ({len(tasks)} tasks) on {workers} processes: {wall:.1f} s wall, "
          f"{result['points_per_minute']:.2f} points/min, {result['minutes_per_100_points']:.1f} min per 100 "
          f"points; {result['task_seconds_per_point']:.1f} task-s per point (target: 100 points in <= 10 min)")
    return 0


MAX_SOAK_MINUTES = 7 * 24 * 60


def _soak(args) -> int:
    from ..ros.params import NODE_SETTINGS, default_settings
    from .bench_soak import soak

    if not (math.isfinite(args.soak) and 0 < args.soak <= MAX_SOAK_MINUTES):
        raise ConfigError(f"--soak: got {args.soak:g}; accepted: minutes in (0, {MAX_SOAK_MINUTES}]")
    size = NODE_SETTINGS["max_bag_size_mb"]
    if args.max_bag_size_mb is None:
        args.max_bag_size_mb = default_settings()["max_bag_size_mb"]
    if not (math.isfinite(args.max_bag_size_mb) and size.low <= args.max_bag_size_mb <= size.high):
        raise ConfigError(f"--max-bag-size-mb: got {args.max_bag_size_mb:g}; accepted: {size.accepted()}")
    r = soak(args.soak, args.max_bag_size_mb, log=None if args.json else print, keep_files=args.keep_files)
    if not args.json:
        print(f"node RSS at {r['baseline_s'] / 60:.1f} min {r['rss_mb_at_baseline']:.1f} MB, at the end "
              f"({r['minutes']:g} min) {r['rss_mb_end']:.1f} MB: growth {r['growth_mb']:+.1f} MB "
              f"(slope {r['slope_mb_per_min']:+.2f} MB/min, max {r['rss_mb_max']:.1f} MB); "
              f"{r['files_written']} file(s), {r['bytes_written'] / 1e9:.2f} GB written "
              f"(max_bag_size_mb {r['max_bag_size_mb']:g})")
    if args.json:
        print_json(r)
    else:  # the figures as one JSON line, for logs
        print(json_text({k: v for k, v in r.items() if k != "samples"}, indent=None))
    return 0


def _node(args) -> int:
    from .bench_node import node_bench

    r = node_bench(sim_s=1.0 if args.quick else 2.0, rounds=3 if args.quick else 5,
                   log=None if args.json else print, kernel_cpu=args.kernel_cpu)
    if args.json:
        print_json(r)
        return 0
    for key, text in (("no_subscriber", "all topics published, recording on, no subscriber"),
                      ("with_subscriber", "the same, with a subscriber to every topic in another process")):
        x = r[key]
        where = f"both kernels on CPU {r['kernel_cpu']}" if r["kernel_cpu"] >= 0 else "not pinned"
        print(f"{text}: node / kernel real-time factor at {r['speed_rpm']:g} r/min ({r['case']}, {where}) "
              f"median ratio {x['median_ratio']:.2f} (best node {x['best_node_rtf']:.2f}x, best kernel "
              f"{x['best_kernel_rtf']:.2f}x)")
    print(f"sensors on ({r['sensors']['daq_rate_hz']:g} Hz DAQ): median {r['sensors']['median_ratio']:.3f} of the "
          f"node's real-time factor without them (target: at least 0.85)")
    print(f"real_time_factor 1 kept pace at every speed: {all(p['kept_pace'] for p in r['pacing'])}")
    return 0
