"""``gearbox-sim calibrate``: search the choices the paper leaves open for the point that reproduces it best.

The paper gives neither the load torque nor the mesh or structural damping, and those decide whether its
phenomena exist in the model at all. This module scores operating points of those open choices against every
claim that ``gearbox-sim paper`` checks, with the same classifier and the same verdict rules
(:func:`gearbox_sim_node.studies.paper.speed_claims` and :func:`~gearbox_sim_node.studies.paper.parameter_claims`):

1. **Pre-screen**, on a coarse grid (input torque log-spaced, mesh damping ratio, Rayleigh ratio): every sweep
   of the paper's studies (the three speed sweeps on a coarser speed grid) at ``PRESCREEN_SUBSTEPS`` steps per
   sample, scored on every claim; the operating points of Figures 11, 13, 15 and 17 are read from the nearest
   step of the sweep of the same parameter.
2. **Refinement** around the best pre-screened points: a finer local grid, pre-screened the same way.
3. **Phase**: the best pre-screened points again at each transmission-error phase of ``PHASES_DEG``.
4. **Full studies** for the best pre-screened points: every study of ``gearbox-sim paper`` at its step
   (``paper.PAPER_SUBSTEPS``), scored on all claims; the final ranking uses only these.

Every task (one study at one point) is deterministic and is appended to a JSON-lines file as soon as it is
done, so an interrupted calibration resumes where it stopped and ends with the same answer as one that was not
interrupted. Tasks run on local processes or on a Dask cluster; Ctrl-C or SIGTERM stops the running tasks at
their next chunk (what is finished is kept).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import paper
from ..analysis.sweep_analysis import SWEEP_REL_TOL, intervals
from ..model.config import ConfigError, apply_overrides, flatten, load_config, step_rate_hz
from .sweep import (SWEEP_PARAMETERS, StopFlag, SweepInterrupted, run_in_process, run_on_dask,
                    run_on_local_pool)

# open choice -> (accepted range, spacing of the coarse grid). Their config keys are SWEEP_PARAMETERS'.
OPEN_CHOICES = {
    "input_torque": ((0.1, 200.0), "log"),
    "mesh_damping_ratio": ((0.01, 0.10), "linear"),
    "rayleigh_damping_ratio": ((0.005, 0.05), "log"),
}
# The coarse grid's default span of each choice: its accepted range, but for the torque, whose accepted range
# reaches below 1 N m because the best points of the 1-200 N m grid lay on its lower edge: the refinement around
# them may step below it.
COARSE_RANGES = {name: bounds for name, (bounds, _) in OPEN_CHOICES.items()} | {"input_torque": (1.0, 200.0)}
PRESCREEN_SPEEDS = 80
PRESCREEN_SPEED_RANGE = (100.0, 8000.0)  # r/min, as the paper's speed figures
SETTLE_PERIODS, RECORD_PERIODS = 300, 100
# The pre-screen's steps per output sample (10 us at 20 kHz), coarser than the node's default: the pre-screen only
# ranks the points, the full studies at paper.PAPER_SUBSTEPS decide. Fixed, with the modal cutoff, so that the
# tasks already computed stay valid whatever the node's default step and cutoff (a task is keyed by its base
# model, see base_digest).
PRESCREEN_SUBSTEPS = 5
CALIBRATION_CUTOFF_HZ = 20000.0
FINE_REL_TOL = paper.FINE_REL_TOL
TOLERANCES = (SWEEP_REL_TOL, FINE_REL_TOL)


def _axis(name: str, n: int, lo: float | None = None, hi: float | None = None) -> list[float]:
    (a, b), spacing = OPEN_CHOICES[name]
    lo, hi = (COARSE_RANGES[name][0] if lo is None else lo), (COARSE_RANGES[name][1] if hi is None else hi)
    if not (a <= lo <= hi <= b):
        raise ConfigError(f"calibrate {name}: got {lo:g}..{hi:g}; accepted: within [{a:g}, {b:g}]")
    if n < 1:
        raise ConfigError(f"calibrate {name} points: got {n}; accepted: >= 1")
    if n == 1:
        return [float(math.sqrt(lo * hi) if spacing == "log" else 0.5 * (lo + hi))]
    v = np.geomspace(lo, hi, n) if spacing == "log" else np.linspace(lo, hi, n)
    return [float(f"{x:.4g}") for x in v]


COARSE_POINTS = {"input_torque": 9, "mesh_damping_ratio": 4, "rayleigh_damping_ratio": 3}  # the coarse grid
REFINE_BEST, FULL_BEST = 3, 6  # refine around this many best points; full studies for this many
# The transmission error's phase phi_1 (Eq. 5; the paper does not give it) sets where the error's peak falls
# against the TVMS's, so it is searched too: the PHASE_BEST best pre-screened points at each of PHASES_DEG. The
# grid's points carry no phase and run at phi_1 = 0 (prescreen_overrides), whatever the base config holds.
PHASE_BEST = 10
PHASES_DEG = tuple(float(d) for d in range(0, 360, 45))


def coarse_grid(n_torque: int = COARSE_POINTS["input_torque"], n_xi: int = COARSE_POINTS["mesh_damping_ratio"],
                n_rayleigh: int = COARSE_POINTS["rayleigh_damping_ratio"], ranges: dict | None = None) -> list[dict]:
    """The pre-screen's points: every combination of the three axes, each over ``COARSE_RANGES`` unless
    ``ranges`` ({choice: (lo, hi)}) gives another span inside its accepted range (``OPEN_CHOICES``)."""
    ranges = ranges or {}
    axes = {"input_torque": _axis("input_torque", n_torque, *ranges.get("input_torque", (None, None))),
            "mesh_damping_ratio": _axis("mesh_damping_ratio", n_xi, *ranges.get("mesh_damping_ratio", (None, None))),
            "rayleigh_damping_ratio": _axis("rayleigh_damping_ratio", n_rayleigh,
                                            *ranges.get("rayleigh_damping_ratio", (None, None)))}
    return [{"input_torque": t, "mesh_damping_ratio": x, "rayleigh_damping_ratio": r}
            for t in axes["input_torque"] for x in axes["mesh_damping_ratio"] for r in axes["rayleigh_damping_ratio"]]


def refine_around(point: dict, grid: list[dict]) -> list[dict]:
    """A 3 x 3 x 3 local grid centred on ``point``, at half the coarse grid's spacing on each axis (kept inside
    the accepted ranges)."""
    out = []
    steps = {}
    for name, ((lo, hi), spacing) in OPEN_CHOICES.items():
        vals = sorted({p[name] for p in grid})
        if len(vals) < 2:
            steps[name] = [point[name]]
            continue
        if spacing == "log":
            h = math.sqrt(vals[1] / vals[0])
            cand = [point[name] / h, point[name], point[name] * h]
        else:
            h = 0.5 * (vals[1] - vals[0])
            cand = [point[name] - h, point[name], point[name] + h]
        steps[name] = sorted({float(f"{min(hi, max(lo, c)):.4g}") for c in cand})
    for t in steps["input_torque"]:
        for x in steps["mesh_damping_ratio"]:
            for r in steps["rayleigh_damping_ratio"]:
                out.append({"input_torque": t, "mesh_damping_ratio": x, "rayleigh_damping_ratio": r})
    return out


def point_overrides(point: dict) -> list[str]:
    """The point as config overrides (each choice's config key from SWEEP_PARAMETERS, or CONFIG_CHOICES for the
    choices that are not numbers to sweep)."""
    out = []
    for name, value in sorted(point.items()):
        if name in CONFIG_CHOICES:
            out.append(f"{CONFIG_CHOICES[name]}={value}")
            continue
        keys, factor, _, _ = SWEEP_PARAMETERS[name]
        out += [f"{k}={value * factor!r}" for k in keys]
    return out


# ------------------------------------------------------------------------------------------------ tasks
@dataclass(frozen=True)
class Settings:
    """How long each step runs and how fine the grids are (part of every task's identity)."""

    settle_periods: int = SETTLE_PERIODS
    record_periods: int = RECORD_PERIODS
    prescreen_speeds: int = PRESCREEN_SPEEDS
    quick: bool = False  # the full stage on the paper's quick grids (for tests and trials)

    def as_list(self) -> list:
        return [self.settle_periods, self.record_periods, self.prescreen_speeds, self.quick]


QUICK_SETTINGS = Settings(settle_periods=60, record_periods=40, prescreen_speeds=20, quick=True)  # a trial run


@dataclass(frozen=True)
class Task:
    stage: str  # "prescreen" or "full"
    point: tuple  # sorted (name, value) pairs
    study: str  # the study's key
    settings: Settings = Settings()

    @property
    def id(self) -> str:
        return json.dumps([self.stage, list(map(list, self.point)), self.study, self.settings.as_list()])


def _slim(result: dict) -> dict:
    """What the claims read of a classification (the evidence text is left out of the task file)."""
    name = result["parameter"]
    steps = [{name: r[name], "speed_rpm": r["speed_rpm"], "motion": r["motion"]} for r in result["steps"]]
    return {"parameter": name, "unit": result["unit"], "steps": steps,
            "intervals": intervals([r[name] for r in steps], [r["motion"] for r in steps])}


def prescreen_studies(settings: Settings = Settings()) -> list[paper.Study]:
    """The pre-screen's sweeps: the paper's, the three speed sweeps of Figures 7-9 on a coarser speed grid (the
    parameter sweeps on the paper's grids; quick settings take its quick grids)."""
    sweeps, _ = paper.studies(quick=settings.quick)
    speeds = list(np.linspace(*PRESCREEN_SPEED_RANGE, settings.prescreen_speeds))
    for st in sweeps:
        if st.key in paper.SPEED_SWEEPS:
            st.values = speeds
    return sweeps


# The operating points of Figures 11, 13, 15 and 17, read in the pre-screen from the nearest step of the sweep
# of the same parameter (a quasi-static sweep rather than a start from the static equilibrium).
POINT_SOURCES = {"fig11": "fig09_coupled", "fig13": "fig12_backlash", "fig15": "fig14_mesh_stiffness",
                 "fig17": "fig16_bearing_stiffness"}


STEP_CHECK_REFINEMENT = 4  # the step check runs the pre-screen's sweeps at this many times finer a step


def _study(task: Task) -> paper.Study:
    if task.stage in ("prescreen", "stepcheck"):
        return next(s for s in prescreen_studies(task.settings) if s.key == task.study)
    sweeps, points = paper.studies(quick=task.settings.quick)
    return next(s for s in sweeps + [p for g in points.values() for p in g] if s.key == task.study)


def run_task(task: Task, config_path=None, base_overrides=(), stop=None) -> dict:
    """One study at one point, in this process: its classification at both tolerances and its largest
    abs(DTE) at the section. Raises SweepInterrupted if ``stop`` is raised first."""
    study = _study(task)
    overrides = list(base_overrides) + point_overrides(dict(task.point))
    if task.stage == "full":
        overrides += paper.PAPER_SOLVER_OVERRIDES
    elif task.stage == "stepcheck":
        default = load_config(config_path, base_overrides)["solver"]["substeps"]
        overrides.append(f"solver.substeps={STEP_CHECK_REFINEMENT * default}")
    t0 = time.perf_counter()
    paper.run_in_process(study, task.settings.settle_periods, task.settings.record_periods, config_path, overrides,
                         stop=stop, classify=False)
    cache: dict = {}
    # The task file keeps only the motions, which the Lyapunov estimate changes only where the 0-1 test is
    # undecided: it is computed there alone.
    res = {f"{tol:g}": _slim(paper.classified([study], tol, cache, second_opinion=False)[study.key])
           for tol in TOLERANCES}
    return {"id": task.id, "results": res, "dte_peak": paper.dte_peak(study), "wall_s": time.perf_counter() - t0}


def _run_task_or_none(config_path, base_overrides, task: Task, stop) -> dict | None:
    """run_task as an executor's work item: None when its stop flag was raised first (nothing is kept)."""
    try:
        return run_task(task, config_path, base_overrides, stop=stop)
    except SweepInterrupted:
        return None


# ------------------------------------------------------------------------------------------------ scoring
def score_point(stage: str, point: dict, done: dict[str, dict], tol: float = SWEEP_REL_TOL,
                settings: Settings = Settings()) -> list:
    """The claims (title, studies, checks) of a point whose tasks are all in ``done`` (by task id)."""
    key = f"{tol:g}"
    pt = tuple(sorted(point.items()))

    def task_row(k):
        return done[Task(stage, pt, k, settings).id]

    if stage == "prescreen":
        sweeps = prescreen_studies(settings)
        _, points = paper.studies(quick=settings.quick)
        results = {s.key: task_row(s.key)["results"][key] for s in sweeps}
        for group, source in POINT_SOURCES.items():
            swept = results[source]
            name = swept["parameter"]
            for st in points[group]:
                row = min(swept["steps"], key=lambda r: abs(r[name] - st.values[0]))
                results[st.key] = {"parameter": name, "unit": swept["unit"], "steps": [row]}
    else:
        sweeps, points = paper.studies(quick=settings.quick)
        results = {s.key: task_row(s.key)["results"][key] for s in sweeps + [p for g in points.values() for p in g]}
    fine = None if tol != SWEEP_REL_TOL else \
        {k: task_row(k)["results"][f"{FINE_REL_TOL:g}"] for k in paper.SPEED_SWEEPS}
    peaks = {k: task_row(k)["dte_peak"] for k in ("fig18_radial", "fig18_axial")}
    return paper.speed_claims(sweeps, points, results, fine) + paper.parameter_claims(sweeps, points, results, peaks)


def checks_of(claims: list) -> list[tuple[str, str, bool | None]]:
    """The claims' checks, with the figure group's title in front of each claim."""
    return [(f"{title.split(' (')[0]}: {c[0]}", c[1], c[2]) for title, _, checks in claims for c in checks]


def agreed(claims: list) -> int:
    return sum(1 for c in checks_of(claims) if c[2] is True)


@dataclass
class PointScore:
    stage: str
    point: dict
    score: int  # claims agreed at the classifier's tolerance
    total: int  # claims checked
    checks: list  # (claim, ours, agrees) at the classifier's tolerance
    borderline: list[str] = field(default_factory=list)  # claims whose verdict differs at FINE_REL_TOL


def score(stage: str, point: dict, done: dict, settings: Settings = Settings()) -> PointScore:
    coarse = checks_of(score_point(stage, point, done, SWEEP_REL_TOL, settings))
    fine = checks_of(score_point(stage, point, done, FINE_REL_TOL, settings))
    flips = [a[0] for a, b in zip(coarse, fine) if a[2] != b[2]]
    return PointScore(stage, point, sum(1 for c in coarse if c[2] is True), len(coarse), coarse, flips)


# ------------------------------------------------------------------------------------------------ running
def prescreen_overrides(base_overrides=()) -> list[str]:
    """The base model's overrides with the pre-screen's step, the calibration's modal cutoff and a zero
    transmission-error phase first (an override of the caller's comes later and wins; a point's phase, after
    both)."""
    return [f"solver.substeps={PRESCREEN_SUBSTEPS}", f"solver.modal_cutoff_hz={CALIBRATION_CUTOFF_HZ}",
            "mesh.te_phase=0.0", *base_overrides]


def base_digest(config_path=None, base_overrides=()) -> str:
    """A digest of the base model every task of a calibration runs on, less the keys each point sets: tasks of
    another base model (another config file or override) are not taken as done."""
    varied = {k for name in OPEN_CHOICES for k in SWEEP_PARAMETERS[name][0]}
    base = {k: v for k, v in flatten(load_config(config_path, base_overrides)).items() if k not in varied}
    return hashlib.sha256(json.dumps(base, sort_keys=True, default=str).encode()).hexdigest()[:16]


class TaskFile:
    """The finished tasks, one JSON line each, appended and flushed as they come (the resume point). Rows of
    another base model than ``base`` (see :func:`base_digest`) are kept in the file but not taken as done."""

    def __init__(self, path: Path, base: str | None = None):
        self.path = Path(path)
        self.base = base
        self.done: dict[str, dict] = {}
        if self.path.exists():
            lines = self.path.read_text().splitlines()
            for n, line in enumerate(lines, 1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    if n == len(lines):
                        continue  # a line cut by a kill: that task runs again
                    raise ConfigError(f"{self.path}: line {n} is not JSON; accepted: a calibrate task file") from None
                if base is None or row.get("base") == base:
                    self.done[row["id"]] = row
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def add(self, row: dict) -> None:
        if self.base is not None:
            row = row | {"base": self.base}
        self.done[row["id"]] = row
        with self.path.open("a") as f:
            f.write(json.dumps(row, allow_nan=False) + "\n")
            f.flush()


def run_tasks(tasks: list[Task], store: TaskFile, *, workers: int = 1, dask_scheduler: str | None = None,
              config_path=None, base_overrides=(), progress: bool = False, stop: StopFlag | None = None,
              desc: str = "calibrate") -> bool:
    """Run the tasks not yet in ``store``; True if all are done, False if stopped first."""
    todo = [t for t in tasks if t.id not in store.done]
    if not todo:
        return True
    stop = stop if stop is not None else StopFlag()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="task", desc=desc)

    def absorb(row):
        if row is not None:
            store.add(row)
        if bar is not None:
            bar.update(1)

    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {s: signal.signal(s, lambda signum, frame: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    work = functools.partial(_run_task_or_none, config_path, tuple(base_overrides))
    try:
        if dask_scheduler:
            run_on_dask(work, todo, dask_scheduler, stop, absorb)
        elif workers <= 1:
            run_in_process(work, todo, stop, absorb)
        else:
            run_on_local_pool(work, todo, workers, stop, absorb)
    finally:
        if bar is not None:
            bar.close()
        for s, h in previous.items():
            signal.signal(s, h)
    return all(t.id in store.done for t in tasks)


def prescreen_tasks(points: list[dict], settings: Settings = Settings()) -> list[Task]:
    keys = [s.key for s in prescreen_studies(settings)]
    return [Task("prescreen", tuple(sorted(p.items())), k, settings) for p in points for k in keys]


def stepcheck_tasks(point: dict, settings: Settings = Settings()) -> list[Task]:
    return [Task("stepcheck", t.point, t.study, settings) for t in prescreen_tasks([point], settings)]


def step_agreement(point: dict, done: dict, settings: Settings = Settings()) -> tuple[int, int, list]:
    """(steps classified alike, steps compared, [(study, swept value, unit, default step's motion, finer
    step's)]) of the pre-screen's sweeps at ``point``, at the default step against STEP_CHECK_REFINEMENT times
    finer."""
    same = total = 0
    differ = []
    key = f"{SWEEP_REL_TOL:g}"
    for t in prescreen_tasks([point], settings):
        a = done[t.id]["results"][key]
        b = done[Task("stepcheck", t.point, t.study, settings).id]["results"][key]
        name = a["parameter"]
        fine = {r[name]: r["motion"] for r in b["steps"]}
        for r in a["steps"]:
            if r[name] in fine:
                total += 1
                if fine[r[name]] == r["motion"]:
                    same += 1
                else:
                    differ.append((t.study, r[name], a["unit"], r["motion"], fine[r[name]]))
    return same, total, differ


def step_classification(substeps: list[int], config_path=None, base_overrides=(), settings: Settings = Settings(),
                        log=None) -> list[dict]:
    """How far the step moves the classification: the pre-screen's three speed sweeps at the configured point, at
    each ``substeps`` n against n x STEP_CHECK_REFINEMENT, and against n again on the next stretch of the motion
    (settled a record longer: what one step's verdicts repeat to, the classifier's own limit). One row per n:
    steps alike and compared for each pair."""
    later = dataclasses.replace(settings, settle_periods=settings.settle_periods + settings.record_periods)
    runs: dict = {}

    def motions(n: int, st: Settings) -> dict:
        if (n, st) not in runs:
            got = {}
            for key in paper.SPEED_SWEEPS:
                row = run_task(Task("prescreen", (), key, st), config_path,
                               list(base_overrides) + [f"solver.substeps={n}"])
                got[key] = {s["speed_rpm"]: s["motion"] for s in row["results"][f"{SWEEP_REL_TOL:g}"]["steps"]}
            runs[(n, st)] = got
            if log:
                log(f"substeps {n}{' (later stretch)' if st is later else ''}: classified")
        return runs[(n, st)]

    def alike(a: dict, b: dict) -> tuple[int, int]:
        pairs = [(a[k][v], b[k][v]) for k in a for v in a[k] if v in b[k]]
        return sum(x == y for x, y in pairs), len(pairs)

    rows = []
    for n in substeps:
        finer, again = alike(motions(n, settings), motions(STEP_CHECK_REFINEMENT * n, settings)), \
            alike(motions(n, settings), motions(n, later))
        rows.append({"substeps": n, "finer_substeps": STEP_CHECK_REFINEMENT * n, "alike_finer": finer[0],
                     "compared_finer": finer[1], "alike_later": again[0], "compared_later": again[1]})
    return rows


def full_tasks(points: list[dict], settings: Settings = Settings()) -> list[Task]:
    sweeps, pts = paper.studies(quick=settings.quick)
    keys = [s.key for s in sweeps] + [p.key for g in pts.values() for p in g]
    return [Task("full", tuple(sorted(p.items())), k, settings) for p in points for k in keys]


@dataclass
class Calibration:
    coarse: list[dict]
    refined: list[dict]
    prescreened: list[PointScore]  # every pre-screened point, best first
    full: list[PointScore]  # the points scored on all claims, best first
    wall_s: dict  # per stage
    tasks_s: dict  # summed task time per stage (core seconds)
    complete: bool
    sensitivity: list[PointScore] = field(default_factory=list)  # other open choices at the best pre-screened point
    step_check: tuple | None = None  # step_agreement at the best point
    prescreen_step_s: float = math.nan  # the pre-screen's integration step on the calibration's base model
    sensitivity_full: list[PointScore] = field(default_factory=list)  # full studies of the rivals among them
    default_point: dict | None = None  # the base config's values of the open choices (the shipped default)
    phased: list[dict] = field(default_factory=list)  # the best points at each transmission-error phase


def _rank(scores: list[PointScore]) -> list[PointScore]:
    # ties: fewer borderline verdicts first, then the lighter load (closer to linear), then the grid order
    return sorted(scores, key=lambda s: (-s.score, len(s.borderline), s.point["input_torque"]))


def calibrate(store_path: Path, *, grid: list[dict] | None = None, refine_best: int = REFINE_BEST,
              full_best: int = FULL_BEST, phase_best: int = PHASE_BEST,
              workers: int = 1, dask_scheduler: str | None = None, config_path=None, base_overrides=(),
              progress: bool = False, stop: StopFlag | None = None, log=None,
              settings: Settings = Settings(), check_others: bool = True) -> Calibration:
    """Pre-screen ``grid`` (default :func:`coarse_grid`), refine around the ``refine_best`` best points,
    pre-screen those, pre-screen the ``phase_best`` best at each transmission-error phase of PHASES_DEG, then
    run the full studies of the ``full_best`` best pre-screened points. Resumable: tasks already in
    ``store_path`` are not run again."""
    shipped = default_point(config_path, base_overrides)  # before the pre-screen's own overrides
    base_overrides = prescreen_overrides(base_overrides)
    store = TaskFile(store_path, base_digest(config_path, base_overrides))
    stop = stop if stop is not None else StopFlag()
    grid = grid if grid is not None else coarse_grid()
    kw = dict(workers=workers, dask_scheduler=dask_scheduler, config_path=config_path,
              base_overrides=base_overrides, progress=progress, stop=stop)
    wall, refined, phased, full = {}, [], [], []
    t0 = time.perf_counter()
    ok = run_tasks(prescreen_tasks(grid, settings), store, desc="pre-screen", **kw)
    wall["prescreen"] = time.perf_counter() - t0
    scored = _rank([score("prescreen", p, store.done, settings) for p in grid]) if ok else []
    if ok and refine_best > 0:
        seen = {tuple(sorted(p.items())) for p in grid}
        for s in scored[:refine_best]:
            for p in refine_around(s.point, grid):
                if tuple(sorted(p.items())) not in seen:
                    seen.add(tuple(sorted(p.items())))
                    refined.append(p)
        t0 = time.perf_counter()
        ok = run_tasks(prescreen_tasks(refined, settings), store, desc="refine", **kw)
        wall["refine"] = time.perf_counter() - t0
        if ok:
            scored = _rank(scored + [score("prescreen", p, store.done, settings) for p in refined])
    if ok and phase_best > 0:
        phased = [s.point | {"te_phase_deg": ph} for s in scored[:phase_best] for ph in PHASES_DEG]
        t0 = time.perf_counter()
        ok = run_tasks(prescreen_tasks(phased, settings), store, desc="phase", **kw)
        wall["phase"] = time.perf_counter() - t0
        if ok:
            scored = _rank(scored + [score("prescreen", p, store.done, settings) for p in phased])
    if ok and full_best > 0:
        best = [s.point for s in scored[:full_best]]
        t0 = time.perf_counter()
        ok = run_tasks(full_tasks(best, settings), store, desc="full studies", **kw)
        wall["full"] = time.perf_counter() - t0
        if ok:
            full = _rank([score("full", p, store.done, settings) for p in best])
    sens, sens_full, check = [], [], None
    if ok and check_others and scored:
        best = (full or scored)[0].point
        anchor = next(s for s in scored if s.point == best)  # its pre-screen score
        others = sensitivity_points(best)
        t0 = time.perf_counter()
        ok = run_tasks(prescreen_tasks(others, settings) + stepcheck_tasks(best, settings), store,
                       desc="other choices, step check", **kw)
        wall["checks"] = time.perf_counter() - t0
        if ok:
            sens = [score("prescreen", p, store.done, settings) for p in others]
            check = step_agreement(best, store.done, settings)
            # a reading that pre-screens at least as well as the best point gets the full studies too
            rivals = [s.point for s in sens if s.score >= anchor.score]
            t0 = time.perf_counter()
            ok = run_tasks(full_tasks(rivals, settings), store, desc="other choices, full studies", **kw)
            wall["checks_full"] = time.perf_counter() - t0
            if ok:
                sens_full = [score("full", p, store.done, settings) for p in rivals]
    if log:
        log(f"calibrate: {len(store.done)} tasks in {store.path}{'' if ok else ' (stopped: run again to resume)'}")
    ours = {t.id for t in prescreen_tasks(grid + refined + phased, settings)} | \
        {t.id for t in full_tasks([s.point for s in full], settings)}
    tasks_s = {}
    for i in ours & set(store.done):  # this calibration's tasks only, whenever they ran
        parts = json.loads(i)
        stage, study = parts[0], parts[2]
        seconds = store.done[i].get("wall_s", 0.0)
        tasks_s[stage] = tasks_s.get(stage, 0.0) + seconds
        if stage == "prescreen" and study in paper.SPEED_SWEEPS:
            tasks_s["prescreen_speed_sweeps"] = tasks_s.get("prescreen_speed_sweeps", 0.0) + seconds
    prescreen_step_s = 1.0 / step_rate_hz(load_config(config_path, base_overrides))
    return Calibration(grid, refined, scored, full, wall, tasks_s, ok, sens, check, prescreen_step_s, sens_full,
                       shipped, phased)


def default_point(config_path=None, base_overrides=()) -> dict:
    """The searched choices' values in the config with the caller's overrides (each in its sweep parameter's
    unit)."""
    flat = flatten(load_config(config_path, base_overrides))
    return {name: flat[SWEEP_PARAMETERS[name][0][0]] / SWEEP_PARAMETERS[name][1]
            for name in (*OPEN_CHOICES, "te_phase_deg")}


def _same_point(a: dict, b: dict) -> bool:
    # the grid's values are rounded to 4 digits, as the config's comment quotes them; no phase is phase 0
    return all(math.isclose(a[k], b[k], rel_tol=1e-3) for k in OPEN_CHOICES) and \
        math.isclose(a.get("te_phase_deg", 0.0), b.get("te_phase_deg", 0.0), abs_tol=1e-6)


# ------------------------------------------------------------------------------------------------ sensitivity
# Open choices beyond the grid's three, each tried at the best pre-screened point: choice -> ((value, what that
# value reads the paper as), ...). A numeric choice is a sweep parameter (SWEEP_PARAMETERS); the others name their
# config key in CONFIG_CHOICES.
SENSITIVITY = {
    "te_amplitude_um": ((7.05, "the paper's 14.1 um e_m read as peak-to-peak"), (28.2, "e_m doubled")),
    "bearing_damping": ((300.0, "the paper's 1000 N s/m bearing damping over 3.3"), (3000.0, "times 3")),
    "backlash_um": ((12.0, "the paper's 12 um tooth backlash read as b0 instead of 2 b0"),),
    "bearing_clearance_um": ((3.0, "the paper's 6 um bearing backlash read as a diametral clearance"),),
    "mesh_stiffness_amplitude": ((3.0e7, "the paper's 6e7 N/m TVMS amplitude read as peak-to-peak"),),
    "stiffness_waveform": (("harmonic", "a sinusoidal TVMS of the same mean and amplitude"),
                           ("rectangular", "a rectangular TVMS (from the contact ratio), same mean and amplitude")),
    "drive_direction": ((-1, "the other flank driving"),),
}
CONFIG_CHOICES = {"stiffness_waveform": "mesh.stiffness_waveform", "drive_direction": "gears.drive_direction"}


def sensitivity_points(best: dict) -> list[dict]:
    return [best | {name: v} for name, pairs in SENSITIVITY.items() for v, _ in pairs]


# ------------------------------------------------------------------------------------------------ the report
def same_simulation_claims(settings: Settings = Settings()) -> list[str]:
    """Keys of the operating-point studies that run exactly the base model at 4000 r/min (so one simulation
    answers all of them, whatever the paper says of each)."""

    def effective(st: paper.Study) -> tuple[dict, float]:
        """The config the point study runs and its speed (less the bound the bearing studies widen)."""
        cfg = paper.study_config(st)
        spec = paper.study_spec(st, cfg, 1, 1)
        flat = flatten(apply_overrides(cfg, spec.overrides(st.values[0])))
        flat.pop("solver.max_displacement")
        return flat, spec.speed_of(st.values[0])

    _, points = paper.studies(quick=settings.quick)
    every = [p for g in points.values() for p in g]
    base = effective(next(st for st in points["fig11"] if st.values[0] == 4000.0))
    return [st.key for st in every if effective(st) == base]


def _fmt_value(v) -> str:
    return v if isinstance(v, str) else f"{v:g}"


def _fmt_point(p: dict) -> str:
    extra = [f"{k} {_fmt_value(v)}" for k, v in p.items() if k not in OPEN_CHOICES and k != "te_phase_deg"]
    return (f"{p['input_torque']:g} N·m, ξ {p['mesh_damping_ratio']:g}, Rayleigh {p['rayleigh_damping_ratio']:.3g}"
            + (f", φ1 {p['te_phase_deg']:g}°" if p.get("te_phase_deg") else "")
            + (f" ({', '.join(extra)})" if extra else ""))


def plot_heatmaps(cal: Calibration, path: Path) -> Path:
    """Pre-screen claims agreed over torque x mesh damping ratio, one panel per Rayleigh ratio of the grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {tuple(sorted(s.point.items())): s for s in cal.prescreened}
    torques = sorted({p["input_torque"] for p in cal.coarse})
    xis = sorted({p["mesh_damping_ratio"] for p in cal.coarse})
    rays = sorted({p["rayleigh_damping_ratio"] for p in cal.coarse})
    total = cal.prescreened[0].total if cal.prescreened else 1
    fig, axes = plt.subplots(1, len(rays), figsize=(4.2 * len(rays) + 1, 3.8), squeeze=False, sharey=True)
    im = None
    for ax, r in zip(axes[0], rays):
        z = np.full((len(xis), len(torques)), np.nan)
        for i, x in enumerate(xis):
            for j, t in enumerate(torques):
                s = by.get(tuple(sorted({"input_torque": t, "mesh_damping_ratio": x,
                                          "rayleigh_damping_ratio": r}.items())))
                if s is not None:
                    z[i, j] = s.score
        im = ax.imshow(z, origin="lower", aspect="auto", vmin=0, vmax=total, cmap="viridis")
        for i in range(len(xis)):
            for j in range(len(torques)):
                if np.isfinite(z[i, j]):
                    ax.text(j, i, f"{z[i, j]:.0f}", ha="center", va="center", fontsize=7,
                            color="white" if z[i, j] < 0.6 * total else "black")
        ax.set_xticks(range(len(torques)), [f"{t:.3g}" for t in torques], rotation=60, fontsize=7)
        ax.set_yticks(range(len(xis)), [f"{x:.3g}" for x in xis], fontsize=7)
        ax.set_xlabel("input torque (N·m)")
        ax.set_title(f"Rayleigh ratio {r:.3g}", fontsize=9)
    axes[0][0].set_ylabel("mesh damping ratio ξ")
    fig.colorbar(im, ax=axes[0].tolist(), label=f"pre-screen claims agreed (of {total})")
    fig.suptitle(f"Claims agreed in the pre-screen (every study at a {cal.prescreen_step_s * 1e6:g} us step)",
                 fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_report(cal: Calibration, path: Path, figdir: Path, workers: int, scheduler: str,
                 settings: Settings = Settings()) -> Path:
    """docs/paper_calibration.md: method, heat maps, best points and their verdicts, unmet claims, borderline
    verdicts, the other open choices' effect."""
    path, figdir = Path(path), Path(figdir)
    rel = lambda p: Path(p).resolve().relative_to(path.parent.resolve()).as_posix()  # noqa: E731
    heat = plot_heatmaps(cal, figdir / "heatmap_prescreen.png")
    n_pre = len(cal.coarse) + len(cal.refined) + len(cal.phased)
    speed_sweeps_s = cal.tasks_s.get("prescreen_speed_sweeps", 0.0) / max(n_pre, 1)  # per pre-screened point
    L = ["# Calibrating what the paper leaves open", "",
         "Written by `gearbox-sim calibrate` (do not edit by hand; rerun it). The paper gives neither the load "
         "torque nor the mesh or structural damping, nor the transmission error's phase; this search scores "
         "points of those four choices against "
         "every claim that `gearbox-sim paper` checks, with the same classifier and the same verdict rules "
         f"(tolerance {SWEEP_REL_TOL:g} of the orbit's size; verdicts re-checked at {FINE_REL_TOL:g}).", "",
         "## Method", "",
         f"1. **Pre-screen** of a coarse grid of {len(cal.coarse)} points (input torque log-spaced "
         f"{min(p['input_torque'] for p in cal.coarse):g}–{max(p['input_torque'] for p in cal.coarse):g} N·m, "
         f"ξ {min(p['mesh_damping_ratio'] for p in cal.coarse):g}–"
         f"{max(p['mesh_damping_ratio'] for p in cal.coarse):g}, "
         f"Rayleigh ratio {min(p['rayleigh_damping_ratio'] for p in cal.coarse):g}–"
         f"{max(p['rayleigh_damping_ratio'] for p in cal.coarse):g}): the three speed sweeps (tooth only, "
         f"uncoupled, coupled; {settings.prescreen_speeds} speeds {PRESCREEN_SPEED_RANGE[0]:g}–"
         f"{PRESCREEN_SPEED_RANGE[1]:g} r/min, {settings.settle_periods} settle + {settings.record_periods} "
         "recorded mesh periods per step) and the five parameter sweeps of Figures 12, 14, 16 and 18 on the "
         f"paper's grids, at a {cal.prescreen_step_s * 1e6:g} µs step ({PRESCREEN_SUBSTEPS} substeps), scored on every "
         "claim (the operating points of Figures 11, "
         "13, 15 and 17 read from the nearest step of the sweep of the same parameter).",
         f"2. **Refinement**: a 3 × 3 × 3 grid at half the coarse spacing around the best pre-screened points, "
         f"inside the accepted ranges (input torque {OPEN_CHOICES['input_torque'][0][0]:g}–"
         f"{OPEN_CHOICES['input_torque'][0][1]:g} N·m, so below the coarse grid's lowest torque too) "
         f"({len(cal.refined)} new points), pre-screened the same way.",
         (f"3. **Phase**: the {len(cal.phased) // len(PHASES_DEG)} best pre-screened points again at "
          f"transmission-error phases φ1 = {', '.join(f'{d:g}' for d in PHASES_DEG)}° ({len(cal.phased)} points; "
          "the grid's points run at φ1 = 0). The paper gives no phase, and φ1 sets where the error's peak falls "
          "against the TVMS's." if cal.phased else "3. **Phase**: not searched (`--phase-best 0`); every point "
          "runs at φ1 = 0."),
         f"4. **Full studies** of the {len(cal.full)} best pre-screened points: every study of `gearbox-sim "
         f"paper` ({'quick' if settings.quick else 'full'} grids) at its step "
         f"({paper.PAPER_SUBSTEPS} substeps per sample), scored on all claims. The ranking below uses only these.",
         "",
         f"Cost: the pre-screen's {n_pre} points (each 3 cases × {settings.prescreen_speeds} speeds and the "
         f"parameter sweeps) took {cal.tasks_s.get('prescreen', 0.0):.0f} task-seconds, "
         f"{cal.tasks_s.get('prescreen', 0.0) / max(n_pre, 1):.1f} per point, so "
         f"{60 * n_pre * workers / max(cal.tasks_s.get('prescreen', 0.0), 1e-9):.1f} points per minute on {workers} "
         f"{scheduler} with the cores to themselves. The three speed sweeps alone (3 cases × "
         f"{settings.prescreen_speeds} speeds, {settings.settle_periods} + {settings.record_periods} periods) took "
         f"{speed_sweeps_s:.1f} task-seconds per point: 100 points in {100 * speed_sweeps_s / workers / 60:.1f} "
         f"minutes on {workers} {scheduler}. The full studies "
         f"{cal.tasks_s.get('full', 0.0):.0f} task-seconds for {len(cal.full)} points (a task's seconds are "
         "measured where it ran, with whatever else that machine was doing).", "",
         f"![pre-screen heat maps]({rel(heat)})", ""]
    if cal.full:
        total = cal.full[0].total
        L += ["## Best points (full studies)", "",
              f"| rank | input torque (N·m) | ξ | Rayleigh ratio | φ1 (°) | claims agreed (of {total}) | borderline |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
        for i, s in enumerate(cal.full, 1):
            L.append(f"| {i} | {s.point['input_torque']:g} | {s.point['mesh_damping_ratio']:g} | "
                     f"{s.point['rayleigh_damping_ratio']:.3g} | {s.point.get('te_phase_deg', 0.0):g} | "
                     f"{s.score} ({100 * s.score / total:.0f} %) | {len(s.borderline)} |")
        shipped = cal.default_point
        rank = next((i for i, s in enumerate(cal.full, 1) if shipped and _same_point(s.point, shipped)), None)
        if shipped is not None:
            where = (f"rank {rank} with {cal.full[rank - 1].score} claims" if rank else
                     "not among the fully studied points")
            verdict = ("the top score; the default moves only to a point that scores more, not to another of "
                       "equal score" if rank and cal.full[rank - 1].score == cal.full[0].score else
                       "below the top score; the default should move to rank 1")
            L += ["", f"The shipped default ({_fmt_point(shipped)}) is {where}, {verdict}."]
        shown = [(i, s) for i, s in enumerate(cal.full, 1) if i <= 3 or i == rank]  # the default's too
        top = [s for _, s in shown]
        L += ["", "### Claim by claim", "",
              "| claim | " + " | ".join(f"#{i}: {_fmt_point(s.point)}" for i, s in shown) + " |",
              "| --- |" + " --- |" * len(top)]
        for j, c in enumerate(top[0].checks):
            cells = []
            for s in top:
                ours, ok = s.checks[j][1], s.checks[j][2]
                mark = {True: "agree", False: "disagree", None: "not comparable"}[ok]
                cells.append(f"{mark}{' (borderline)' if s.checks[j][0] in s.borderline else ''}: {ours}")
            L.append(f"| {c[0]} | " + " | ".join(cells) + " |")
        unmet = [j for j, c in enumerate(top[0].checks) if not any(s.checks[j][2] is True for s in cal.full)]
        L += ["", "## Claims no point satisfies", "",
              f"Of the {len(cal.full)} fully studied points, none agrees with these claims (what each found):", ""]
        for j in unmet:
            found = sorted({s.checks[j][1] for s in cal.full})
            L.append(f"* {top[0].checks[j][0]} — ours: {'; '.join(found)}")
        same = same_simulation_claims(settings)
        if same:
            L += ["", f"* **The paper contradicts itself at 4000 r/min.** The studies {', '.join(same)} all run "
                  "exactly the base model at 4000 r/min (checked: their effective configurations are equal), so "
                  "one simulation answers all of them; the paper reports chaos in Figure 11 and period-1 in "
                  "Figures 13, 15 and 17 for the same point. At most all but one of these claims can agree, "
                  "whatever the model."]
        L += ["", "## Borderline verdicts", "",
              f"Claims whose verdict changes between the {SWEEP_REL_TOL:g} and {FINE_REL_TOL:g} tolerances "
              "(the strobe scatter is then comparable to the tolerance, so the verdict rests on it):", ""]
        for s in cal.full:
            L.append(f"* {_fmt_point(s.point)}: " + ("; ".join(s.borderline) if s.borderline else "none"))
    if cal.step_check is not None:
        same, total, differ = cal.step_check
        best = (cal.full or cal.prescreened)[0].point
        L += ["", "## The step", "",
              f"At the best point ({_fmt_point(best)}) the pre-screen's sweeps (three speed, five parameter) "
              f"at the pre-screen's {cal.prescreen_step_s * 1e6:g} µs "
              f"step and at a {STEP_CHECK_REFINEMENT}× finer one classify {same} of {total} steps alike "
              f"({100 * same / max(total, 1):.1f} %)." + (" The others:" if differ else ""), ""]
        L += [f"* {k} at {v:.4g}{' ' + u if u else ''}: {a} at the pre-screen's step, {b} at the finer"
              for k, v, u, a, b in differ]
    sensitivity = cal.sensitivity
    if sensitivity:
        base_full = (cal.full or [None])[0]
        base = next(s for s in cal.prescreened if s.point == (base_full or cal.prescreened[0]).point)
        L += ["", "## The other open choices", "",
              f"Score at the best point ({_fmt_point(base.point)}: {base.score} of {base.total} "
              "pre-screened" + (f", {base_full.score} in the full studies" if base_full else "") + ") with one "
              "more open choice moved to another reading of the paper; a reading that pre-screens at least as "
              "well as the point itself gets the full studies too:", "",
              "| change | reading | pre-screen claims agreed | full studies |", "| --- | --- | --- | --- |"]
        for s in sensitivity:
            moved = [(k, v) for k, v in s.point.items() if base.point.get(k) != v]
            change = ", ".join(f"{k} = {_fmt_value(v)}" for k, v in moved)
            reading = "; ".join(dict(SENSITIVITY[k])[v] for k, v in moved if k in SENSITIVITY)
            f = next((f for f in cal.sensitivity_full if f.point == s.point), None)
            L.append(f"| {change} | {reading} | {s.score} of {s.total} | "
                     f"{f'{f.score} of {f.total}' if f else '—'} |")
    L += ["", "## Pre-screen ranking (top 15)", "", "| input torque (N·m) | ξ | Rayleigh ratio | φ1 (°) | "
          "claims agreed | borderline |", "| --- | --- | --- | --- | --- | --- |"]
    for s in cal.prescreened[:15]:
        L.append(f"| {s.point['input_torque']:g} | {s.point['mesh_damping_ratio']:g} | "
                 f"{s.point['rayleigh_damping_ratio']:.3g} | {s.point.get('te_phase_deg', 0.0):g} | "
                 f"{s.score} of {s.total} | {len(s.borderline)} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")
    return path
