"""``gearbox-sim calibrate``: search the choices the paper leaves open for the point that reproduces it best."""

from __future__ import annotations

import os
from pathlib import Path

from ..model.config import ConfigError
from .common import positive, print_result

HELP = "search the paper's open choices (load, damping) for the best agreement; writes docs/paper_calibration.md"


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ConfigError(f"range: got {text!r}; accepted: LOW:HIGH, two numbers") from None
    return lo, hi


def add_arguments(p) -> None:
    from ..studies.calibrate import (COARSE_POINTS, COARSE_RANGES, FULL_BEST, OPEN_CHOICES, PHASE_BEST, PHASES_DEG,
                                     REFINE_BEST)

    p.add_argument("--config", type=Path, default=None, help="base model config YAML (default: msg_configs/paper.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one base parameter (repeatable); the calibrated choices are set per point")
    for name, ((lo, hi), spacing) in OPEN_CHOICES.items():
        flag = name.replace("_", "-")
        p.add_argument(f"--{flag}-range", type=_range, default=None, metavar="LOW:HIGH",
                       help=f"{name} range of the coarse grid ({spacing}; default {COARSE_RANGES[name][0]:g}:"
                            f"{COARSE_RANGES[name][1]:g}; accepted within {lo:g}:{hi:g})")
    for flag, name in (("--torque-points", "input_torque"), ("--xi-points", "mesh_damping_ratio"),
                       ("--rayleigh-points", "rayleigh_damping_ratio")):
        p.add_argument(flag, type=int, default=COARSE_POINTS[name],
                       help=f"coarse grid: values of {name} (default {COARSE_POINTS[name]})")
    p.add_argument("--refine-best", type=int, default=REFINE_BEST,
                   help=f"refine around this many best points (default {REFINE_BEST})")
    p.add_argument("--phase-best", type=int, default=PHASE_BEST,
                   help=f"try this many best points at each transmission-error phase "
                        f"{', '.join(f'{d:g}' for d in PHASES_DEG)} deg (default {PHASE_BEST}; 0: phase 0 only)")
    p.add_argument("--full-best", type=int, default=FULL_BEST,
                   help=f"full studies for this many points (default {FULL_BEST})")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    p.add_argument("--dask-scheduler", default=None, metavar="ADDRESS",
                   help="run the tasks on this Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--tasks", type=Path, default=Path("out/calibration/tasks.jsonl"),
                   help="finished tasks, kept for resuming (default out/calibration/tasks.jsonl)")
    p.add_argument("--report", type=Path, default=Path("docs/paper_calibration.md"),
                   help="the report to write (default docs/paper_calibration.md); its figures go beside it")
    p.add_argument("--quick", action="store_true", help="short steps and the paper's quick grids (a trial run)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (it shows only on a terminal)")
    p.add_argument("--json", action="store_true")


def run(args) -> int:
    import sys

    from ..studies import calibrate as cal

    for name, value in (("--torque-points", args.torque_points), ("--xi-points", args.xi_points),
                        ("--rayleigh-points", args.rayleigh_points)):
        if not 1 <= value <= 50:
            raise ConfigError(f"{name}: got {value}; accepted: 1 to 50")
    for name, value in (("--refine-best", args.refine_best), ("--phase-best", args.phase_best),
                        ("--full-best", args.full_best)):
        if not 0 <= value <= 50:
            raise ConfigError(f"{name}: got {value}; accepted: 0 to 50")
    if args.workers is not None:
        positive("--workers", args.workers, "processes")
    ranges = {n: getattr(args, f"{n}_range") for n in cal.OPEN_CHOICES if getattr(args, f"{n}_range")}
    grid = cal.coarse_grid(args.torque_points, args.xi_points, args.rayleigh_points, ranges)
    settings = cal.QUICK_SETTINGS if args.quick else cal.Settings()
    from ..model.config import load_config

    load_config(args.config, args.overrides)  # a bad base config is refused before anything runs
    workers = int(args.workers or os.cpu_count() or 1)
    progress = False if args.no_progress else sys.stderr.isatty()
    result = cal.calibrate(args.tasks, grid=grid, refine_best=args.refine_best, phase_best=args.phase_best,
                           full_best=args.full_best,
                           workers=workers, dask_scheduler=args.dask_scheduler, config_path=args.config,
                           base_overrides=args.overrides, progress=progress, settings=settings)
    scheduler = args.dask_scheduler or ("local processes" if workers > 1 else "local process")
    summary = {"tasks": str(args.tasks), "complete": result.complete, "points_prescreened": len(result.prescreened),
               "points_fully_studied": len(result.full), "wall_s": result.wall_s}
    if result.complete:
        report = cal.write_report(result, args.report, args.report.parent / "paper_calibration", workers, scheduler,
                                  settings)
        best = (result.full or result.prescreened)[0]
        summary |= {"report": str(report), "best": best.point, "claims_agreed": best.score,
                    "claims_checked": best.total}
    else:
        summary["resume"] = "interrupted: run the same command again to resume"
    print_result(summary, args.json)
    return 0 if result.complete else 1
