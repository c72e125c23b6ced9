"""``gearbox-sim paper``: the seed paper's studies (section 3.2 and section 4), reproduced with one command.

Runs the sweeps of Figures 7-10, 12, 14, 16 and 18 and the operating points of Figures 11, 13, 15 and 17 as
offline sweeps (recordings in the node's layout), draws our version of each figure, classifies every step
(period-n, quasi-periodic, chaotic) and writes ``paper_reproduction.md``: per figure and per claim of the
paper, our figure, our intervals, and a verdict — agree, disagree or not comparable — computed from the
classification, not written by hand.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..analysis.bifurcation import plot_bifurcation
from ..analysis.recording import read_recording
from ..analysis.sweep_analysis import (CLASS_CHANNELS, SWEEP_REL_TOL, StepPoints, classify_steps, motion_at,
                                      recorded_step_points, swept_parameter)
from ..model.config import load_config
from .sweep import SWEEP_PARAMETERS, make_spec, run_sweep, sweep_step_points

CASE_TITLES = {"tooth_only": "tooth backlash only", "uncoupled": "tooth and bearing backlash, not coupled",
               "coupled": "coupled tooth-bearing backlash"}


@dataclass
class Study:
    key: str
    figure: str
    title: str
    case: str
    parameter: str
    values: list[float]
    speed_rpm: float = 4000.0
    result: dict = field(default_factory=dict)
    recording: Path | None = None
    rec: object = None  # the Recording read back from ``recording`` (read once)
    steps: list[StepPoints] = field(default_factory=list)  # what the classifier reads, step by step
    png: Path | None = None


def studies(quick: bool) -> tuple[list[Study], dict[str, list[Study]]]:
    """The sweeps and the operating-point runs (quick: coarser grids for a fast check)."""
    n_speed = 40 if quick else 160
    n_par = 12 if quick else 40
    speeds = list(np.linspace(100.0, 8000.0, n_speed))
    sweeps = [Study("fig07_tooth_only", "7", "speed sweep, tooth backlash only", "tooth_only", "speed_rpm", speeds),
              Study("fig08_uncoupled", "8", "speed sweep, bearing and tooth backlash not coupled", "uncoupled",
                    "speed_rpm", speeds),
              Study("fig09_coupled", "9, 10", "speed sweep, coupled tooth-bearing backlash", "coupled",
                    "speed_rpm", speeds),
              Study("fig12_backlash", "12", "half backlash b0 at 4000 r/min", "coupled", "backlash_um",
                    list(np.linspace(0.2, 8.0, n_par))),
              Study("fig14_mesh_stiffness", "14", "mesh stiffness coefficient s at 4000 r/min", "coupled",
                    "mesh_stiffness_scale", list(np.linspace(0.2, 6.0, n_par))),
              Study("fig16_bearing_stiffness", "16", "bearing stiffness coefficient r at 4000 r/min", "coupled",
                    "bearing_stiffness_scale", list(np.geomspace(0.01, 10.0, n_par))),
              Study("fig18_radial", "18", "radial bearing stiffness coefficient at 4000 r/min", "coupled",
                    "bearing_radial_stiffness_scale", list(np.geomspace(0.01, 10.0, n_par))),
              Study("fig18_axial", "18", "axial bearing stiffness coefficient at 4000 r/min", "coupled",
                    "bearing_axial_stiffness_scale", list(np.geomspace(0.01, 10.0, n_par)))]
    points = {
        "fig11": [Study(f"fig11_{v:g}rpm", "11", f"{v:g} r/min", "coupled", "speed_rpm", [v])
                  for v in (1000.0, 3000.0, 4000.0, 6000.0, 7400.0, 8000.0)],
        "fig13": [Study(f"fig13_b{v:g}um", "13", f"b0 = {v:g} um", "coupled", "backlash_um", [v])
                  for v in (0.6, 1.8, 3.0, 4.0, 6.0, 8.0)],
        "fig15": [Study(f"fig15_s{v:g}", "15", f"s = {v:g}", "coupled", "mesh_stiffness_scale", [v])
                  for v in (0.5, 1.0, 2.0, 2.8, 4.0, 6.0)],
        "fig17": [Study(f"fig17_r{v:g}", "17", f"r = {v:g}", "coupled", "bearing_stiffness_scale", [v])
                  for v in (0.1, 0.5, 1.0, 2.0, 4.0, 8.0)],
    }
    return sweeps, points


def study_config(study: Study, config_path=None, overrides=()) -> dict:
    """The model config a study runs on: the base model with the study's case (the one rule for ``paper`` and
    ``calibrate`` alike)."""
    extra = [f"model.case={study.case}"]
    if "bearing" in study.parameter:
        # r = 0.01 puts the static bearing deflection at several mm: allow it rather than stop at 1 mm
        extra.append("solver.max_displacement=0.05")
    return load_config(config_path, list(overrides) + extra)


def study_spec(study: Study, cfg: dict, settle: int, record: int):
    return make_spec(cfg, study.parameter, study.values, study.speed_rpm, settle, record)


def _run(study: Study, recordings: Path, settle: int, record: int, workers, log, base) -> None:
    cfg = study_config(study, *base)
    spec = study_spec(study, cfg, settle, record)
    path = recordings / f"{study.key}.mcap"
    if path.exists():
        path.unlink()
    t0 = time.perf_counter()
    summary = run_sweep(cfg, spec, path, workers=workers if len(study.values) > 1 else 1, progress=False)
    if summary["aborted"]:  # Ctrl-C: the studies after this one are not started
        raise RuntimeError(f"{study.key}: {summary['aborted']} (its recording {path} keeps them)")
    study.recording = path
    study.rec = read_recording(path)
    study.steps = recorded_step_points(study.rec)
    study.result = classify_steps(study.steps, *swept_parameter(study.rec), file=str(path), case=study.case)
    if log:
        log(f"{study.key}: {len(study.values)} steps in {time.perf_counter() - t0:.1f} s")


def run_in_process(study: Study, settle: int, record: int, config_path=None, overrides=(), stop=None,
                   classify: bool = True) -> None:
    """Run a study in this process without writing a recording (the calibration's path): the same blocks as
    :func:`_run`, so the same Poincare points and the same classification. ``classify=False`` leaves
    ``study.result`` to the caller (the calibration classifies the points at its own tolerances)."""
    cfg = study_config(study, config_path, overrides)
    spec = study_spec(study, cfg, settle, record)
    study.steps = sweep_step_points(cfg, spec, stop=stop)
    if classify:
        study.result = classify_steps(study.steps, study.parameter, SWEEP_PARAMETERS[study.parameter][2],
                                      case=study.case)


def _num(v) -> str:
    return "none" if v is None else f"{v:.0f}"


def separation_onset(study: Study) -> float | None:
    """The first swept value whose record window has the teeth apart at some sample (full-rate contact state)."""
    from ..analysis.recording import read_signals

    rec = study.rec
    t, state = read_signals(rec, ["contact_state"])
    for s, v in zip(rec.sweep_steps(), study.result["steps"]):
        inside = (t >= s.record_start_s) & (t < s.record_end_s)
        if np.any(state[inside, 0] == 0.0):
            return v[study.result["parameter"]]
    return None


def clearance_fraction(study: Study) -> float:
    """Fraction of the recorded samples with at least one bearing translation inside its clearance."""
    from .. import signals as sg
    from ..analysis.recording import read_signals
    from ..model.bearing import inside_clearance

    rec = study.rec
    names = [c.name for c in sg.CHANNELS if c.group == "bearings"]  # x, y, z of each bearing, in order
    _, x = read_signals(rec, names)
    return float(np.mean(inside_clearance(x, rec.config["bearings"], rec.config["model"]["case"]))) if len(x) \
        else math.nan


def _first(result: dict, motion: str) -> float | None:
    for r in result["steps"]:
        if r["motion"] == motion:
            return r[result["parameter"]]
    return None


def _width(result: dict, motion: str) -> float:
    """Parameter width covered by steps of ``motion`` (each step counts half-way to its neighbours)."""
    name = result["parameter"]
    v = np.array([r[name] for r in result["steps"]])
    if len(v) < 2:
        return 0.0
    edges = np.concatenate([[v[0]], (v[1:] + v[:-1]) / 2, [v[-1]]])
    return float(sum(edges[i + 1] - edges[i] for i, r in enumerate(result["steps"]) if r["motion"] == motion))


def _fmt_intervals(result: dict) -> str:
    unit = result["unit"]
    return "; ".join(f"{i['motion']} {i['from']:.4g}–{i['to']:.4g}{' ' + unit if unit else ''}"
                     if i["steps"] > 1 else f"{i['motion']} at {i['from']:.4g}{' ' + unit if unit else ''}"
                     for i in result["intervals"])


VERDICTS = {True: "agree", False: "disagree", None: "not comparable"}


def _verdict(checks: list[tuple[str, str, bool | None]]) -> str:
    """A figure's summary: how many of its claims agree, disagree, are not comparable."""
    counts = {v: sum(1 for c in checks if VERDICTS[c[2]] == v) for v in VERDICTS.values()}
    return ", ".join(f"{n} {v}" for v, n in counts.items() if n) or "no claim"


# The paper's statements about single operating points: (figure group, swept value) -> the motion it reports.
POINT_CLAIMS = {
    "fig11": {1000.0: "period-1", 3000.0: "chaotic", 4000.0: "chaotic", 6000.0: "period-3", 7400.0: "period-2",
              8000.0: "period-1"},
    "fig13": {6.0: "period-1"},
    "fig15": {1.0: "period-1"},
    "fig17": {0.1: "period-1", 0.5: "period-2", 1.0: "period-1", 2.0: "chaotic", 4.0: "chaotic", 8.0: "chaotic"},
}
SPEED_SWEEPS = ("fig07_tooth_only", "fig08_uncoupled", "fig09_coupled")


def _point_checks(points: list[Study], results: dict, expected: dict[float, str]) -> list[tuple[str, str, bool]]:
    out = []
    for st in points:
        v = st.values[0]
        if v in expected:
            ours = results[st.key]["steps"][0]["motion"]
            want = expected[v]
            ok = ours == want if want != "periodic" else ours.startswith("period")
            out.append((f"{st.title}: paper {want}", ours, ok))
    return out


def speed_claims(sweeps: list[Study], points: dict[str, list[Study]], results: dict, fine: dict | None) -> list:
    """The claims of Figures 7-11 (the three speed sweeps and the operating points of Figure 11):
    [(title, studies, [(paper says, we find, agrees)])]. ``results``: each study's classification by key;
    ``fine``: the three speed sweeps' classification at the tighter tolerance (for the widths' text), or None."""
    by = {s.key: s for s in sweeps}
    tooth, unc, cpl = (results[k] for k in SPEED_SWEEPS)
    first_unc, first_cpl = _first(unc, "chaotic"), _first(cpl, "chaotic")
    w = {k: _width(results[k], "chaotic") for k in SPEED_SWEEPS}
    at_fine = "" if fine is None else \
        "; " + " / ".join(f"{_width(fine[k], 'chaotic'):.0f}" for k in SPEED_SWEEPS[::-1]) + \
        f" at {FINE_REL_TOL:g}"
    checks = [("coupled enters chaos at a lower speed than uncoupled (paper: ~1500 vs ~2500 r/min)",
               f"first chaotic step: coupled {_num(first_cpl)}, uncoupled {_num(first_unc)} r/min",
               None if first_cpl is None and first_unc is None else
               (first_cpl is not None and (first_unc is None or first_cpl < first_unc))),
              ("coupled has the wider chaotic region",
               f"chaotic width: coupled {w['fig09_coupled']:.0f}, uncoupled {w['fig08_uncoupled']:.0f}, "
               f"tooth only {w['fig07_tooth_only']:.0f} r/min (at the {SWEEP_REL_TOL:g} tolerance{at_fine})",
               w["fig09_coupled"] > w["fig08_uncoupled"] if w["fig09_coupled"] + w["fig08_uncoupled"] > 0
               else None),
              ("coupled: period-3 at 3650–4200 r/min", f"ours at 3900: {motion_at(cpl, 3900.0)}",
               motion_at(cpl, 3900.0) == "period-3"),
              ("coupled: chaos at 4600–5200 r/min", f"ours at 4900: {motion_at(cpl, 4900.0)}",
               motion_at(cpl, 4900.0) == "chaotic")]
    return [("Figures 7–9 (§3.2): the three cases", [by[k] for k in SPEED_SWEEPS], checks),
            ("Figures 10–11 (§4.1): speed", points["fig11"],
             _point_checks(points["fig11"], results, POINT_CLAIMS["fig11"]))]


def parameter_claims(sweeps: list[Study], points: dict[str, list[Study]], results: dict,
                     dte_peak: dict[str, float]) -> list:
    """The claims of Figures 12-18 (backlash, mesh and bearing stiffness at 4000 r/min), as :func:`speed_claims`;
    ``dte_peak``: the largest abs(DTE) at the Poincare section of the two Figure 18 sweeps, m."""
    by = {s.key: s for s in sweeps}
    out = []
    bk = results["fig12_backlash"]
    checks = [(f"b = {v:g} um: paper {m}", f"ours (b0 = {v:g} um): {motion_at(bk, v)}", motion_at(bk, v) == m)
              for v, m in ((0.6, "period-1"), (1.8, "period-2"), (3.0, "chaotic"))]
    out.append(("Figures 12–13 (§4.2): backlash at 4000 r/min", [by["fig12_backlash"]] + points["fig13"],
                checks + _point_checks(points["fig13"], results, POINT_CLAIMS["fig13"])))
    ms = results["fig14_mesh_stiffness"]
    low = [r["motion"] for r in ms["steps"] if r["mesh_stiffness_scale"] <= 2.8]
    high = [r["motion"] for r in ms["steps"] if r["mesh_stiffness_scale"] > 2.8]
    checks = [("period-1 for s <= 2.8", f"ours for s <= 2.8: {sorted(set(low))}", set(low) == {"period-1"}),
              ("period-3 then chaos above s = 2.8", f"ours above 2.8: {sorted(set(high))}",
               "period-3" in high and "chaotic" in high)]
    out.append(("Figures 14–15 (§4.3): mesh stiffness coefficient s", [by["fig14_mesh_stiffness"]] +
                points["fig15"], checks + _point_checks(points["fig15"], results, POINT_CLAIMS["fig15"])))
    out.append(("Figures 16–17 (§4.4): bearing stiffness coefficient r",
                [by["fig16_bearing_stiffness"]] + points["fig17"],
                _point_checks(points["fig17"], results, POINT_CLAIMS["fig17"])))
    out.append(("Figure 18 (§4.4): radial against axial bearing stiffness", [by["fig18_radial"], by["fig18_axial"]],
                [("the radial case reaches the larger displacement", f"largest abs(DTE) at the section: radial "
                  f"{dte_peak['fig18_radial'] * 1e6:.2f} um, axial {dte_peak['fig18_axial'] * 1e6:.2f} um",
                  dte_peak["fig18_radial"] > dte_peak["fig18_axial"])]))
    return out


FINE_REL_TOL = 2e-3  # the tighter tolerance at which the verdicts are checked again (borderline steps)


def dte_peak(study: Study) -> float:
    """The largest abs(DTE) at the Poincare section over a study's steps, m."""
    i = CLASS_CHANNELS.index("dte")
    return float(max(np.max(np.abs(s.points[:, i])) for s in study.steps if len(s.points)))


def classified(studies_: list[Study], rel_tol: float, cache: dict | None = None,
               second_opinion: bool = True) -> dict:
    """Each study's classification at ``rel_tol``, by key (``cache``, ``second_opinion``: see classify_points)."""
    return {st.key: classify_steps(st.steps, st.parameter, SWEEP_PARAMETERS[st.parameter][2], rel_tol,
                                   cache=cache, second_opinion=second_opinion) for st in studies_}


def evaluate(sweeps: list[Study], points: dict[str, list[Study]], rel_tol: float = SWEEP_REL_TOL) -> list:
    """Every claim of the paper from the studies' Poincare points (``Study.steps``), classified at ``rel_tol``:
    [(title, studies, [(paper says, we find, agrees)])]. The one verdict rule for ``paper`` and ``calibrate``."""
    by = {s.key: s for s in sweeps}
    results = classified(sweeps + [st for g in points.values() for st in g], rel_tol)
    fine = classified([by[k] for k in SPEED_SWEEPS], FINE_REL_TOL)
    peaks = {k: dte_peak(by[k]) for k in ("fig18_radial", "fig18_axial")}
    return speed_claims(sweeps, points, results, fine) + parameter_claims(sweeps, points, results, peaks)


# The studies run at 3.1 us, finer than the node's default step: each claim rests on single classifications, and
# at the default the step moves a few percent of the sweep steps' (docs/solver.md).
PAPER_SUBSTEPS = 16
# The solver settings of every study run at that step: the bearings' springs implicit, which converge faster at
# fine steps (docs/solver.md).
PAPER_SOLVER_OVERRIDES = (f"solver.substeps={PAPER_SUBSTEPS}", "solver.implicit_bearings=true")


def reproduce(out: str | Path = "docs/paper", recordings: str | Path = "out/paper_recordings", quick: bool = False,
              workers: int | None = None, log=print, config_path=None, overrides=()) -> Path:
    """Run every study; write the figures to ``out`` and the report beside it. ``config_path``/``overrides``
    change the base model (default: the paper's, msg_configs/paper.yaml, at ``PAPER_SUBSTEPS`` steps per output
    sample); each study sets its case."""
    overrides = [*PAPER_SOLVER_OVERRIDES, *overrides]
    out, recordings = Path(out), Path(recordings)
    out.mkdir(parents=True, exist_ok=True)
    recordings.mkdir(parents=True, exist_ok=True)
    settle, record = (150, 60) if quick else (300, 100)
    sweeps, points = studies(quick)
    t0 = time.perf_counter()
    for st in sweeps:
        _run(st, recordings, settle, record, workers, log, (config_path, overrides))
        st.png = out / f"{st.key}.png"
        plot_bifurcation(st.rec, st.png)
    from ..analysis.plots import plot_overview

    for group in points.values():
        for st in group:
            _run(st, recordings, settle, record, workers, log, (config_path, overrides))
            st.png = out / f"{st.key}.png"
            plot_overview(st.rec, st.png)
    by = {s.key: s for s in sweeps}
    claims = evaluate(sweeps, points)
    onsets = {k: separation_onset(by[k]) for k in SPEED_SWEEPS}
    onsets["clearance_fraction"] = clearance_fraction(by["fig08_uncoupled"])
    onsets["config"] = by["fig09_coupled"].rec.config
    report = out.parent / "paper_reproduction.md" if out.name == "paper" else out / "paper_reproduction.md"
    _write_report(report, out, claims, sweeps, points, quick, settle, record, time.perf_counter() - t0, onsets)
    (out / "classification.json").write_text(json.dumps({s.key: s.result for s in sweeps} | {
        s.key: s.result for g in points.values() for s in g}, indent=1, default=float))
    if log:
        log(f"wrote {report} and {len(list(out.glob('*.png')))} figures in {out}")
    return report


def _step_us(cfg) -> float:
    return 1e6 / (cfg["solver"]["sample_rate_hz"] * cfg["solver"]["substeps"])


def _write_report(path: Path, figdir: Path, claims, sweeps, points, quick, settle, record, wall, onsets) -> None:
    rel = lambda p: Path(p).resolve().relative_to(path.parent.resolve()).as_posix()  # noqa: E731
    lines = ["# The seed paper's studies, reproduced", "",
             "Written by `gearbox-sim paper` (do not edit by hand; rerun it). "
             f"{'Quick grids. ' if quick else ''}Each step: {settle} mesh periods to settle, {record} recorded; "
             f"the motion is classified from the Poincaré points of (DTE, DTE rate) with "
             "`gearbox_sim_node.analysis.classify` (period-n by recurrence within "
             f"{SWEEP_REL_TOL:g} of the orbit's peak-to-peak size; otherwise the 0-1 test for chaos with the "
             f"largest Lyapunov exponent as second opinion). Step {_step_us(onsets['config']):.3g} us. "
             f"Run time {wall:.0f} s.", "",
             "Verdicts are computed from our classification against the paper's statements in §3.2 and §4.", ""]
    for title, studies_, checks in claims:
        lines += [f"## {title}", "", f"**Claims: {_verdict(checks)}**", "", "| paper says | we find | verdict |",
                  "| --- | --- | --- |"]
        lines += [f"| {a} | {b} | {VERDICTS[ok]} |" for a, b, ok in checks]
        lines.append("")
        for st in studies_:
            lines.append(f"* Figure {st.figure}, {st.title} ({CASE_TITLES[st.case]}): "
                         f"![{st.key}]({rel(st.png)})")
            if len(st.values) > 1:
                lines.append(f"  intervals: {_fmt_intervals(st.result)}")
            else:
                r = st.result["steps"][0]
                lines.append(f"  motion: {r['motion']} — {r['evidence']}")
        lines.append("")
    cfg = onsets.pop("config")
    clear = onsets.pop("clearance_fraction")
    onset_text = ", ".join(f"{k.split('_', 1)[1].replace('_', ' ')} {_num(v)} r/min" for k, v in onsets.items())
    lines += ["## What could explain the differences", "",
              "* **Load, damping and phase.** The paper gives neither the load torque nor the mesh and shaft "
              "damping, nor the transmission error's phase against the TVMS. "
              f"These runs take {cfg['load']['input_torque']:g} N·m on the pinion, a mesh damping ratio of "
              f"{cfg['mesh']['damping_ratio']:g}, {100 * cfg['shafts']['rayleigh_damping_ratio']:g} % Rayleigh "
              f"damping and a phase φ1 of {math.degrees(cfg['mesh']['te_phase']):.4g}°. In our speed sweeps "
              "the teeth first separate (at any sample of a step's record window) "
              f"at: {onset_text}. Below that the mesh never opens and the response is forced; wherever the paper "
              "reports chaos or period-n motion below that speed, this is why we do not. The static mesh "
              "deflection grows with the load, so a lighter load or less damping moves tooth separation, and "
              "with it the impacting regimes, to lower speeds (`load.input_torque`, `mesh.damping_ratio`).",
              "* **Bearing clearance.** In the uncoupled speed sweep "
              f"{100 * clear:.1f} % of the recorded samples have a bearing inside its clearance" +
              (": under this load the static bearing deflection is larger than the clearance, so the bearing dead "
               "zone hardly acts and the uncoupled case behaves almost like the tooth-only case." if clear < 0.01
               else ", so the bearing dead zone shapes the response and the uncoupled case departs from the "
               "tooth-only one."),
              "* **The paper's own claims.** Several contradict one another (at 4000 r/min the base model is chaotic "
              "in Figure 11 and period-1 in Figures 13, 15 and 17; Figure 9's period-3 band 3650–4200 r/min holds "
              "the 4000 r/min of Figure 11's chaos); `docs/paper_calibration.md` shows the search over the load, "
              "the damping and the phase behind these values and why no point agrees with more of them.",
              "* **Backlash definition.** The paper's Table 1 gives a tooth backlash of 12 µm and §4.2 sweeps a "
              "backlash b of 0.6–8 µm without saying whether b is the half or the full gap; we sweep the half "
              "backlash b0 (the full gap is 2 b0 + Δb).",
              "* **Supports and shafts.** The paper's shaft-to-gear and bearing layout, its shear model and its "
              f"time step are not given; our model is 2 × {cfg['shafts']['elements']} Timoshenko elements with the "
              "gears at mid-span and bearings at the shaft ends (docs/model.md).",
              "* **Classification.** The paper judges the motion from pictures; we use a stated tolerance and "
              f"two chaos indicators on {record} Poincaré points per step, which can call a long transient or a "
              "weakly chaotic band quasi-periodic or period-n; the chaotic widths above are given at two "
              "tolerances to show how much a verdict depends on it.", ""]
    path.write_text("\n".join(lines))
