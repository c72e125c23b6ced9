"""A sweep recording, step by step: the swept value, its Poincare points and the motion type, and the intervals
of each motion type along the sweep. Reads recordings of the node and of ``gearbox-sim sweep`` alike."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from .classify import classify_points
from .recording import Recording, RecordingError, read_signals

# Two Poincare points are one when they differ by less than this fraction of the orbit's size (the
# peak-to-peak of the full-rate signal over the step's record window). Measured: in impacting regimes the
# kernel's strobe points of a period-1 orbit scatter by 0.09-0.35 % of the orbit at a 12.5 us step,
# 0.67 % where the mesh stiffness variation dominates (s = 3); the strobe's place inside the step repeats every
# 23 mesh periods at round speeds, and so does the scatter. A tighter tolerance calls such orbits
# quasi-periodic or chaotic.
SWEEP_REL_TOL = 1e-2
CLASS_CHANNELS = ("dte", "dte_rate")


def swept_parameter(rec: Recording) -> tuple[str, str]:
    """(name, unit) of what the recording sweeps: speed_rpm for the node, the program's parameter offline."""
    program = json.loads(rec.metadata.get("program", "{}"))
    name = program.get("parameter", "speed_rpm")
    return name, program.get("unit", "r/min" if name == "speed_rpm" else "")


def step_values(rec: Recording) -> list[float]:
    """The swept value of each completed step, in the order of :meth:`Recording.sweep_steps`."""
    name, _ = swept_parameter(rec)
    ends = {e["step"]: e for e in rec.events if e["event"] == "record_end"}
    return [float(ends[s.step].get(name, s.speed_rpm)) for s in rec.sweep_steps()]


def motion_label(c) -> str:
    return f"period-{c.period}" if c.motion == "period" else c.motion


@dataclass
class StepPoints:
    """One sweep step as the classifier sees it: its swept value, its Poincare points of CLASS_CHANNELS and the
    size of its orbit. Built from a recording (:func:`recorded_step_points`) or straight from a simulated record
    window (``studies``' in-process runs), so both paths classify the same numbers the same way."""

    step: int
    value: float  # in the swept parameter's unit
    speed_rpm: float
    points: np.ndarray  # (m, len(CLASS_CHANNELS)), one row per mesh period
    scale: np.ndarray  # (len(CLASS_CHANNELS),), see orbit_scale


def recorded_step_points(rec: Recording) -> list[StepPoints]:
    """The completed steps of a sweep recording, in the order of :meth:`Recording.sweep_steps`."""
    steps = rec.sweep_steps()
    if not steps:
        raise RecordingError(f"{rec.path}: no completed sweep step (no record_start/record_end markers)")
    cols = [rec.strobe_columns.index(c) for c in CLASS_CHANNELS]
    time, signals = read_signals(rec, list(CLASS_CHANNELS))
    return [StepPoints(s.step, v, s.speed_rpm, s.strobes[:, cols],
                       orbit_scale(time, signals, s.record_start_s, s.record_end_s, s.strobes[:, cols]))
            for s, v in zip(steps, step_values(rec))]


def classify_steps(steps: list[StepPoints], parameter: str, unit: str, rel_tol: float = SWEEP_REL_TOL,
                   file: str | None = None, case: str | None = None, cache: dict | None = None,
                   second_opinion: bool = True) -> dict:
    """Per step: value, speed, motion, period and the evidence; and the parameter intervals of each motion.
    ``cache`` and ``second_opinion``: see classify_points."""
    rows = []
    for s in steps:
        c = classify_points(s.points, rel_tol=rel_tol, scale=s.scale, cache=cache, second_opinion=second_opinion)
        rows.append({"step": s.step, parameter: s.value, "speed_rpm": s.speed_rpm, "motion": motion_label(c),
                     **{k: val for k, val in c.as_dict().items() if k != "motion"}})
    return {"file": file, "case": case, "parameter": parameter, "unit": unit, "rel_tol": rel_tol,
            "channels": list(CLASS_CHANNELS), "steps": rows,
            "intervals": intervals([r[parameter] for r in rows], [r["motion"] for r in rows])}


def classify_sweep(rec: Recording, rel_tol: float = SWEEP_REL_TOL) -> dict:
    """:func:`classify_steps` of a sweep recording."""
    name, unit = swept_parameter(rec)
    return classify_steps(recorded_step_points(rec), name, unit, rel_tol, str(rec.path), rec.metadata.get("case"))


def orbit_scale(time, signals, t_start, t_end, strobes) -> np.ndarray:
    """Per channel, the peak-to-peak of the full-rate motion over the step's record window: the size of the
    orbit, a physical scale for telling Poincare points apart (the strobes' own spread would make a period-1
    orbit's round-off look like structure). Falls back to the strobes' spread if no samples are recorded."""
    inside = (time >= t_start) & (time < t_end)
    scale = np.ptp(signals[inside], axis=0) if np.count_nonzero(inside) > 1 else np.ptp(strobes, axis=0)
    scale = np.asarray(scale, dtype=float)
    scale[~(scale > 0)] = 1.0
    return scale


def intervals(values, labels) -> list[dict]:
    """Runs of equal labels along the sweep: [{motion, from, to, steps}]."""
    out = []
    for v, lab in zip(values, labels):
        if out and out[-1]["motion"] == lab:
            out[-1]["to"] = v
            out[-1]["steps"] += 1
        else:
            out.append({"motion": lab, "from": v, "to": v, "steps": 1})
    return out


def motion_at(result: dict, value: float) -> str:
    """The motion of the step whose value is nearest ``value``."""
    name = result["parameter"]
    row = min(result["steps"], key=lambda r: abs(r[name] - value))
    return row["motion"]
