"""The detection study of ``docs/condition_monitoring.md`` (``gearbox-sim condition-study``): does the condition
monitor find a pinion root crack, and how fast?

Offline runs of the FE model with its sensors (no node): healthy, and a crack of severity 0.1, 0.2 and 0.4 on
pinion tooth 0, at 1000, 3000 and 6000 r/min, ``RECORD_REVOLUTIONS`` pinion revolutions each after
``SETTLE_REVOLUTIONS`` of settling. The healthy baseline of each speed (mean + 3 sigma of each indicator) comes
from a healthy run of ``BASELINE_REVOLUTIONS`` with noise seed ``BASELINE_SEED``; the false-alarm rate is
measured on a second healthy run of ``CHECK_REVOLUTIONS`` with seed ``CHECK_SEED`` (the same stretch of the same
dynamics, another accelerometer noise) and on a third, ``LATE_CHECK_SEED``, that starts where the baseline run ends
(a later stretch of the healthy motion, which in a chaotic regime the baseline has not seen). A crack is *detected*
at the first
revolution whose indicator lies beyond its threshold; the goal is severity 0.2 within ``GOAL_REVOLUTIONS`` at
every speed. The indicators are those of :mod:`gearbox_sim_node.analysis.condition` with its defaults, on its
default channel. Where the goal is missed, the same cases again with a TSA of ``LONG_TSA_REVOLUTIONS`` show
whether the crack is there to be found by a slower detector. The crack's own signature is measured against the
motion's non-synchronous part (:func:`signature`), and a tooth-wise indicator (the largest tooth window's energy of
the TSA's difference signal over the median window's, :func:`tooth_ratio_rows`) is tried beside the monitor's. A
run-up with a crack of severity 0.4 gives the order map. A robust threshold (median + 3 x 1.4826 MAD,
:func:`robust`) is tried beside the mean + 3 sigma one.
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import signals as sg
from ..analysis import condition as cm
from ..model.config import PACKAGE_DIR, apply_overrides, load_config, validate

# The study's model: the paper's at 10.15 N m (msg_configs/paper_10Nm.yaml), not the calibrated default. A
# monitored gearbox runs under load; at the default's 1.4 N m the teeth part at every speed from 150 r/min and the
# study's healthy runs raise false alarms at every speed (docs/model.md, "The load decides the regime").
STUDY_CONFIG_PATH = PACKAGE_DIR / "msg_configs" / "paper_10Nm.yaml"
STUDY_CONFIG_LABEL = f"msg_configs/{STUDY_CONFIG_PATH.name}"  # as the report names it
SPEEDS_RPM = (1000.0, 3000.0, 6000.0)
SEVERITIES = (0.1, 0.2, 0.4)
CRACK_TOOTH = 0
RECORD_REVOLUTIONS = 30  # pinion revolutions recorded of each crack case
BASELINE_REVOLUTIONS = 60  # of the healthy baseline run
CHECK_REVOLUTIONS = 100  # of the healthy false-alarm run
SETTLE_REVOLUTIONS = 13  # about 300 mesh periods, the settling of the paper's studies
BASELINE_SEED = 1
CHECK_SEED = 2
LATE_CHECK_SEED = 3  # the healthy run after the baseline's stretch (its settling: the baseline run's whole length)
GOAL_SEVERITY = 0.2
GOAL_REVOLUTIONS = 10
FALSE_ALARM_LIMIT = 0.05  # a crossing counts as a detection only where the healthy data crosses this rarely


def detected(speed_result: dict, detection: dict) -> bool:
    """A severity's crossing (``detection``, of one speed's ``speed_result``) within GOAL_REVOLUTIONS, with both
    healthy checks' false-alarm rates at most FALSE_ALARM_LIMIT."""
    alarms = max(speed_result["false_alarms"]["any"], speed_result["late_false_alarms"]["any"])
    return detection["any"] is not None and detection["any"] <= GOAL_REVOLUTIONS and alarms <= FALSE_ALARM_LIMIT
# The TSA lengths tried beside the monitor's default: those whose first row can come within the goal (the first
# revolution seen only opens the count, so a TSA of K gives its first row after K + 1 revolutions)
TSA_LENGTHS = tuple(range(3, GOAL_REVOLUTIONS))
LONG_TSA_REVOLUTIONS = 20  # where the goal is missed: the same cases with this longer average...
LONG_RECORD_REVOLUTIONS = (100, 100, 60)  # ...and these longer runs (baseline, false-alarm check, each crack)
RUNUP_RPM = (600.0, 6000.0)
RUNUP_SECONDS = 3.0
RUNUP_SEVERITY = 0.4
SHOWN = ("rms", "kurtosis", "fm0", "fm4", "na4", "sideband_1", "sideband_2", "sideband_3")


@dataclass
class Case:
    speed_rpm: float
    severity: float
    seed: int
    rows: np.ndarray = field(repr=False, default=None)  # the pinion's health rows
    wheel_rows: np.ndarray = field(repr=False, default=None)
    tsa: np.ndarray | None = field(repr=False, default=None)  # the pinion's last TSA
    start_s: float = 0.0  # start of the record (the monitor's first sample)
    wall_s: float = 0.0
    encoder_rows: np.ndarray | None = field(repr=False, default=None)  # the pinion's rows, edges by shaft angle
    motion: str = ""  # the motion type of its Poincare points (dte, dte_rate), as the paper study classifies it
    settle_revolutions: int = SETTLE_REVOLUTIONS
    revs: np.ndarray | None = field(repr=False, default=None)  # the pinion's resampled revolutions (n, points)
    rev_end_s: np.ndarray | None = field(repr=False, default=None)  # their closing edges
    channel_revs: dict | None = field(repr=False, default=None)  # {accelerometer: its resampled revolutions}

    @property
    def label(self) -> str:
        if self.severity:
            return f"crack {self.severity:g}"
        return f"healthy (seed {self.seed}" + ("" if self.settle_revolutions == SETTLE_REVOLUTIONS else
                                               f", after {self.settle_revolutions} revolutions") + ")"

    def revolutions_at(self, t: np.ndarray) -> np.ndarray:
        """Pinion revolutions since the start of the record at times ``t``."""
        return (np.asarray(t) - self.start_s) * self.speed_rpm / 60.0


def case_config(cfg: dict, speed_rpm: float, severity: float, seed: int) -> dict:
    return validate(apply_overrides(cfg, {"sensors.enabled": True, "sensors.noise_seed": seed,
                                          "faults.pinion_crack_tooth": CRACK_TOOTH,
                                          "faults.pinion_crack_severity": severity, "load.speed_rpm": speed_rpm}))


def simulate_sensors(cfg: dict, speed_rpm: float, seconds: float, settle_s: float = 0.0,
                     speed_end_rpm: float | None = None):
    """(sensor time, {channel: samples}, the chunk) of an offline run with the sensors on."""
    from ..solver.stream import make_simulator

    sim = make_simulator(cfg, speed_rpm=speed_rpm)
    if settle_s > 0:
        sim.run_for(settle_s)
    chunk = sim.run_for(seconds, speed_end_rpm)
    return chunk.sensor_time, {c: chunk.sensor(c) for c in sg.SENSOR_CHANNEL_NAMES}, chunk


def motion_type(chunk) -> str:
    """period-n, quasi-periodic or chaotic: the classifier of the paper study on the run's Poincare points."""
    from ..analysis.classify import classify_points
    from ..analysis.sweep_analysis import SWEEP_REL_TOL, motion_label, orbit_scale

    channels = ["dte", "dte_rate"]
    points = np.column_stack([chunk.strobe(c) for c in channels])
    full = np.column_stack([chunk.channel(c) for c in channels])
    scale = orbit_scale(chunk.time, full, chunk.time[0], chunk.time[-1] + 1e-9, points)
    return motion_label(classify_points(points, rel_tol=SWEEP_REL_TOL, scale=scale))


def run_case(cfg: dict, speed_rpm: float, severity: float, seed: int, revolutions: int,
             settings: cm.MonitorSettings | None = None, encoder: bool = False,
             settle_revolutions: int = SETTLE_REVOLUTIONS, all_channels: bool = False) -> Case:
    c = Case(speed_rpm, severity, seed, settle_revolutions=settle_revolutions)
    t0 = _time.perf_counter()
    rev_s = 60.0 / speed_rpm
    t, cols, chunk = simulate_sensors(case_config(cfg, speed_rpm, severity, seed), speed_rpm, revolutions * rev_s,
                                      settle_revolutions * rev_s)
    c.motion = motion_type(chunk)
    teeth = (cfg["gears"]["pinion_teeth"], cfg["gears"]["wheel_teeth"])
    monitor = cm.ConditionMonitor(teeth, settings)
    channel = monitor.settings.channel
    tracker = cm.RevolutionTracker("pinion", monitor.settings.points_per_rev[0])  # the revolutions themselves
    others = {ch: (cm.RevolutionTracker("pinion", monitor.settings.points_per_rev[0]), [])
              for ch in (cm.ACCELEROMETER_CHANNELS if all_channels else ())}
    revs = []
    rows = {s: [] for s in cm.SHAFTS}
    for start in range(0, len(t), 2048):  # in message-sized blocks, as the monitor receives them
        sl = slice(start, start + 2048)
        for r in monitor.feed(t[sl], {k: v[sl] for k, v in cols.items()}):
            rows[cm.SHAFTS[int(r[1])]].append(r)
        revs += tracker.feed(t[sl], cols[channel][sl], cols["pinion_tacho"][sl])
        for ch, (tr, got) in others.items():
            got += tr.feed(t[sl], cols[ch][sl], cols["pinion_tacho"][sl])
    c.revs = np.array([r.samples for r in revs])
    if all_channels:
        c.channel_revs = {ch: np.array([r.samples for r in got]) for ch, (_, got) in others.items()}
    c.rev_end_s = np.array([r.t_end for r in revs])
    n = len(cm.HEALTH_COLUMNS)
    c.rows = np.array(rows["pinion"]).reshape(-1, n)
    if encoder:  # the same record with the revolutions timed by the shaft angle instead of the TTL edges
        c.encoder_rows = cm.condition_table(t, cols, teeth, dataclasses.replace(
            settings or cm.MonitorSettings(), edge_timing="encoder"))["pinion"]
    c.wheel_rows = np.array(rows["wheel"]).reshape(-1, n)
    c.tsa = monitor.states["pinion"].tsa
    c.start_s = float(t[0])
    c.wall_s = _time.perf_counter() - t0
    return c


def detection(case: Case, baseline: cm.Baseline) -> dict:
    """Per indicator, the pinion revolution (since the record's start) of the first row beyond the warn
    threshold, None if never; and ``any``, the first over all indicators."""
    thr = baseline.thresholds("pinion")
    values = case.rows[:, -len(cm.INDICATORS):]
    revs = case.revolutions_at(case.rows[:, 0])
    out = {}
    for i, name in enumerate(cm.INDICATORS):
        hit = np.flatnonzero(values[:, i] > thr[i])
        out[name] = float(revs[hit[0]]) if hit.size else None
    found = [v for v in out.values() if v is not None]
    out["any"] = min(found) if found else None
    out["share_any"] = float((values > thr).any(axis=1).mean()) if len(values) else 0.0
    return out


def tooth_ratio_rows(case: Case, teeth: int, tsa_revolutions: int = cm.DEFAULT_TSA_REVOLUTIONS
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The tooth-wise indicator tried beside the monitor's, per revolution: on the TSA of the last
    ``tsa_revolutions``, the largest of the ``teeth`` tooth windows' mean square of the difference signal over the
    median window's (blind: no knowledge of which tooth). Returns (pinion revolutions since the record's start of
    each row, values)."""
    k = tsa_revolutions
    if case.revs is None or len(case.revs) < k:
        return np.empty(0), np.empty(0)
    cum = np.cumsum(np.vstack([np.zeros(case.revs.shape[1]), case.revs]), axis=0)
    tsa = (cum[k:] - cum[:-k]) / k  # row i: revolutions i .. i + k - 1
    energy = cm.tooth_window_energy(cm.difference_signal(tsa, teeth), teeth)
    return case.revolutions_at(case.rev_end_s[k - 1:]), energy.max(axis=1) / np.median(energy, axis=1)


# Severity GOAL_SEVERITY again on other runs: (label, noise seed, settling revolutions)
OTHER_RUNS = (("noise seed 2", 2, SETTLE_REVOLUTIONS), ("noise seed 3", 3, SETTLE_REVOLUTIONS),
              ("seed 1, a later stretch", BASELINE_SEED, SETTLE_REVOLUTIONS + BASELINE_REVOLUTIONS))


def other_runs(cfg: dict, speed_rpm: float, baseline: cm.Baseline, revolutions: int) -> dict:
    """The goal severity's detection on other runs than the study's crack case (another accelerometer noise, a
    later stretch of the motion), against the same baseline: whether a detection is more than one run's luck."""
    return {label: detection(run_case(cfg, speed_rpm, GOAL_SEVERITY, seed, revolutions, settle_revolutions=settle),
                             baseline) for label, seed, settle in OTHER_RUNS}


def rows_with_tsa(case: Case, teeth: int, tsa_revolutions: int) -> np.ndarray:
    """The pinion's indicator rows of ``case`` as the monitor would give them with a TSA of ``tsa_revolutions``,
    from the case's stored resampled revolutions of the monitor's channel (no new simulation)."""
    state = cm.IndicatorState("pinion", teeth, cm.MonitorSettings(tsa_revolutions=tsa_revolutions))
    ends = case.rev_end_s
    starts = np.concatenate([[2.0 * ends[0] - ends[1]], ends[:-1]]) if len(ends) > 1 else ends
    rows = [state.add(cm.Revolution("pinion", i, t0, t1, samples))
            for i, (t0, t1, samples) in enumerate(zip(starts, ends, case.revs))]
    return np.array([r for r in rows if r is not None]).reshape(-1, len(cm.HEALTH_COLUMNS))


def tsa_lengths(cases: list[Case], teeth: int, lengths=TSA_LENGTHS) -> dict:
    """Per TSA length K: the baseline from ``cases[0]``, both healthy checks' false alarms and each crack's
    detection, as :func:`false_alarms` and :func:`detection` give them for the monitor's default K."""
    out = {}
    for k in lengths:
        got = [dataclasses.replace(c, rows=rows_with_tsa(c, teeth, k)) for c in cases]
        if not len(got[0].rows):
            continue
        base = cm.Baseline.from_rows({"pinion": got[0].rows})
        r = {"false_alarms": false_alarms(got[1], base), "late_false_alarms": false_alarms(got[2], base),
             "first_row_revolution": float(got[0].revolutions_at(got[0].rows[:1, 0])[0]),
             "detection": {f"{c.severity:g}": detection(c, base) for c in got[3:]}}
        r["meets"] = detected(r, r["detection"][f"{GOAL_SEVERITY:g}"]) if f"{GOAL_SEVERITY:g}" in r["detection"] \
            else False
        out[str(k)] = r
    return out


def toothwise(cases: list[Case], teeth: int) -> dict:
    """The tooth-wise indicator's threshold (baseline mean + WARN_SIGMAS sigma), false alarms on the two healthy
    checks and detection of each crack, as :func:`false_alarms` and :func:`detection` give the monitor's."""
    base = tooth_ratio_rows(cases[0], teeth)[1]
    thr = float(base.mean() + cm.WARN_SIGMAS * base.std(ddof=1))
    out = {"mean": float(base.mean()), "sigma": float(base.std(ddof=1)), "threshold": thr, "false_alarms": {},
           "detection": {}}
    for c in cases[1:]:
        revs, values = tooth_ratio_rows(c, teeth)
        beyond = values > thr
        if not c.severity:
            out["false_alarms"][c.label] = float(beyond.mean())
        else:
            out["detection"][f"{c.severity:g}"] = {"first": float(revs[beyond][0]) if beyond.any() else None,
                                                   "share": float(beyond.mean())}
    return out


MAD_SIGMA = 1.4826  # the median absolute deviation times this is a Gaussian's sigma


def robust(cases: list[Case]) -> dict:
    """The monitor's indicators against a robust threshold, tried: median + WARN_SIGMAS x 1.4826 MAD of the
    baseline rows (the same floor, MIN_RELATIVE_SIGMA of the median), false alarms on both healthy checks and the
    first revolution and share of each crack, as with the mean + 3 sigma threshold."""
    values = cases[0].rows[:, -len(cm.INDICATORS):]
    median = np.median(values, axis=0)
    spread = np.maximum(MAD_SIGMA * np.median(np.abs(values - median), axis=0), cm.MIN_RELATIVE_SIGMA * np.abs(median))
    thr = median + cm.WARN_SIGMAS * spread
    out = {"false_alarms": {}, "detection": {}}
    for c in cases[1:]:
        beyond = (c.rows[:, -len(cm.INDICATORS):] > thr).any(axis=1)
        if not c.severity:
            out["false_alarms"][c.label] = float(beyond.mean())
        else:
            revs = c.revolutions_at(c.rows[:, 0])
            out["detection"][f"{c.severity:g}"] = {"first": float(revs[beyond][0]) if beyond.any() else None,
                                                   "share": float(beyond.mean())}
    return out


def signature(cases: list[Case], teeth: int) -> dict:
    """How large the crack's synchronous signature is against the motion's non-synchronous part, in the band of the
    difference signal (what FM4 sees), on the monitor's channel:

    * ``nonsync_rms``: RMS of the baseline run's revolutions less their mean (the part a TSA only attenuates);
    * per other case, ``peak_window_rms``: the largest tooth window's RMS of the difference signal of (that case's
      mean revolution - the baseline's mean revolution), both over the same number of revolutions M; for the late
      healthy check this is what M-revolution averages of healthy motion differ by (the floor of the measurement),
      for a crack it is its signature where it stands above that floor."""
    m = min(len(c.revs) for c in cases)

    def measure(ref: np.ndarray, others: dict) -> dict:
        nonsync = cm.difference_signal(ref - ref.mean(axis=0), teeth)
        got = {"nonsync_rms": float(np.sqrt(np.mean(nonsync ** 2))), "cases": {}}
        for label, revs in others.items():
            energy = cm.tooth_window_energy(cm.difference_signal(revs[:m].mean(axis=0) - ref.mean(axis=0), teeth),
                                            teeth)
            got["cases"][label] = {"peak_window_rms": float(np.sqrt(energy.max())), "window": int(energy.argmax())}
        return got

    out = {"revolutions": m, **measure(cases[0].revs[:m], {c.label: c.revs for c in cases[2:]})}
    with_channels = [c for c in cases[2:] if c.channel_revs is not None]
    out["channels"] = {ch: measure(cases[0].channel_revs[ch][:m], {c.label: c.channel_revs[ch] for c in with_channels})
                       for ch in (cases[0].channel_revs or {})}
    return out


def false_alarms(case: Case, baseline: cm.Baseline) -> dict:
    """Fraction of the healthy check run's rows beyond each threshold, and beyond any."""
    beyond = case.rows[:, -len(cm.INDICATORS):] > baseline.thresholds("pinion")
    out = {name: float(beyond[:, i].mean()) for i, name in enumerate(cm.INDICATORS)}
    out["any"] = float(beyond.any(axis=1).mean())
    out["rows"] = int(len(beyond))
    return out


def run_study(cfg: dict, out: Path, quick: bool = False, log=print) -> dict:
    """Run every case, draw the figures into ``out`` and return the results (see :func:`write_report`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scale = 2 if quick else 1
    revolutions = RECORD_REVOLUTIONS // scale
    t0, cpu0 = _time.perf_counter(), _time.process_time()
    results = {"speeds": {}, "settings": {"record_revolutions": revolutions,
                                          "baseline_revolutions": BASELINE_REVOLUTIONS // scale,
                                          "check_revolutions": CHECK_REVOLUTIONS // scale,
                                          "settle_revolutions": SETTLE_REVOLUTIONS}}
    all_cases = {}
    z = cfg["gears"]["pinion_teeth"]
    for speed in SPEEDS_RPM:
        cases = [run_case(cfg, speed, 0.0, BASELINE_SEED, BASELINE_REVOLUTIONS // scale, encoder=True,
                          all_channels=True),
                 run_case(cfg, speed, 0.0, CHECK_SEED, CHECK_REVOLUTIONS // scale),
                 run_case(cfg, speed, 0.0, LATE_CHECK_SEED, CHECK_REVOLUTIONS // scale,
                          settle_revolutions=SETTLE_REVOLUTIONS + BASELINE_REVOLUTIONS // scale, all_channels=True)]
        cases += [run_case(cfg, speed, s, BASELINE_SEED, revolutions, all_channels=s == GOAL_SEVERITY)
                  for s in SEVERITIES]
        all_cases[speed] = cases
        base = cm.Baseline.from_rows({"pinion": cases[0].rows}, source=f"healthy, seed {BASELINE_SEED}")
        spread = cases[0].rows[:, -len(cm.INDICATORS):].std(axis=0, ddof=1)
        floored = [n for n, sd, sig in zip(cm.INDICATORS, spread, base.sigma["pinion"]) if sig > sd]
        encoder_spread = cases[0].encoder_rows[:, -len(cm.INDICATORS):].std(axis=0, ddof=1)
        r = {"baseline": base.as_dict()["pinion"], "floored": floored,
             "spread": dict(zip(cm.INDICATORS, spread.tolist())),
             "encoder_spread": dict(zip(cm.INDICATORS, encoder_spread.tolist())),
             "false_alarms": false_alarms(cases[1], base), "late_false_alarms": false_alarms(cases[2], base),
             "late_settle_revolutions": cases[2].settle_revolutions,
             "detection": {f"{c.severity:g}": detection(c, base) for c in cases[3:]},
             "toothwise": toothwise(cases, z), "robust": robust(cases), "signature": signature(cases, z),
             "tsa_lengths": tsa_lengths(cases, z),
             "other_runs": other_runs(cfg, speed, base, revolutions),
             "first_row_revolution": float(cases[0].revolutions_at(cases[0].rows[:1, 0])[0])
             if len(cases[0].rows) else None,
             "motion": {c.label: c.motion for c in cases},
             "rows": {c.label: int(len(c.rows)) for c in cases},
             "means": {c.label:
                       {name: float(np.mean(c.rows[:, -len(cm.INDICATORS) + i])) for i, name in
                        enumerate(cm.INDICATORS)} for c in cases}}
        results["speeds"][f"{speed:g}"] = r
        if log:
            d = r["detection"][f"{GOAL_SEVERITY:g}"]
            log(f"{speed:g} r/min: false alarms (any) {r['false_alarms']['any']:.3f}, later stretch "
                f"{r['late_false_alarms']['any']:.3f}; severity {GOAL_SEVERITY:g} "
                f"first detected at revolution {d['any']}; {sum(c.wall_s for c in cases):.1f} s")
        draw_distributions(out / f"indicators_{speed:.0f}rpm.png", cases, base)
    draw_sidebands(out / "sidebands.png", all_cases, cfg["gears"]["pinion_teeth"])
    results["long_tsa"] = {}
    for speed in SPEEDS_RPM:
        r = results["speeds"][f"{speed:g}"]
        if not detected(r, r["detection"][f"{GOAL_SEVERITY:g}"]):
            results["long_tsa"][f"{speed:g}"] = long_average(cfg, speed, scale)
    results["runup"] = run_runup(cfg, out / "runup_order_map.png", quick)
    results["wall_s"] = _time.perf_counter() - t0
    results["cpu_s"] = _time.process_time() - cpu0
    return results


def long_average(cfg: dict, speed: float, scale: int = 1) -> dict:
    """Where the goal is missed: the baseline, the false-alarm check and the cracks again with a TSA of
    ``LONG_TSA_REVOLUTIONS`` (a slower detector: its first row comes that many revolutions later)."""
    settings = cm.MonitorSettings(tsa_revolutions=LONG_TSA_REVOLUTIONS)
    base_revs, check_revs, crack_revs = (n // scale for n in LONG_RECORD_REVOLUTIONS)
    healthy = run_case(cfg, speed, 0.0, BASELINE_SEED, base_revs, settings)
    check = run_case(cfg, speed, 0.0, CHECK_SEED, check_revs, settings)
    late = run_case(cfg, speed, 0.0, LATE_CHECK_SEED, check_revs, settings,
                    settle_revolutions=SETTLE_REVOLUTIONS + base_revs)
    base = cm.Baseline.from_rows({"pinion": healthy.rows})
    cracks = {f"{sev:g}": detection(run_case(cfg, speed, sev, BASELINE_SEED, crack_revs, settings), base)
              for sev in SEVERITIES}
    return {"tsa_revolutions": LONG_TSA_REVOLUTIONS, "revolutions": [base_revs, check_revs, crack_revs],
            "false_alarms": false_alarms(check, base), "late_false_alarms": false_alarms(late, base),
            "late_settle_revolutions": late.settle_revolutions, "detection": cracks}


def run_runup(cfg: dict, png: Path, quick: bool) -> dict:
    from ..analysis.condition_report import draw_order_map

    seconds = RUNUP_SECONDS / (2 if quick else 1)
    c = case_config(cfg, RUNUP_RPM[0], RUNUP_SEVERITY, BASELINE_SEED)
    t, cols, _ = simulate_sensors(c, RUNUP_RPM[0], seconds, settle_s=0.1, speed_end_rpm=RUNUP_RPM[1])
    speed, orders, amp = cm.order_map(t, cols[cm.DEFAULT_CHANNEL], cols["pinion_tacho"], 512)
    z = cfg["gears"]["pinion_teeth"]
    draw_order_map(png, speed, orders, amp, z, "pinion", cm.DEFAULT_CHANNEL,
                   title=f"run-up {RUNUP_RPM[0]:g} -> {RUNUP_RPM[1]:g} r/min in {seconds:g} s, pinion crack "
                         f"{RUNUP_SEVERITY:g} (tooth {CRACK_TOOTH}), {cm.DEFAULT_CHANNEL}")
    return {"png": png.name, "revolutions": int(len(speed)), "seconds": seconds}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_distributions(png: Path, cases: list[Case], base: cm.Baseline) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 4, figsize=(13, 6), constrained_layout=True)
    labels = [c.label.replace(" (", "\n(").replace(", after", ",\nafter") for c in cases]
    thr = base.thresholds("pinion")
    rng = np.random.default_rng(0)
    for ax, name in zip(axes.flat, SHOWN):
        i = cm.INDICATORS.index(name)
        for j, c in enumerate(cases):
            v = c.rows[:, -len(cm.INDICATORS) + i]
            ax.plot(j + rng.uniform(-0.15, 0.15, len(v)), v, ".", ms=4, alpha=0.7)
        ax.axhline(thr[i], color="r", lw=1, ls="--")
        ax.set_xticks(range(len(cases)), labels, fontsize=7)
        ax.set_title(name + (" (log)" if name.startswith("sideband") else ""), fontsize=9)
        if name.startswith("sideband"):
            ax.set_yscale("log")
    fig.suptitle(f"pinion indicators per revolution at {cases[0].speed_rpm:g} r/min; dashed: healthy mean + 3 sigma "
                 f"(seed {BASELINE_SEED})", fontsize=10)
    fig.savefig(png, dpi=100)
    plt.close(fig)


def draw_sidebands(png: Path, all_cases: dict, z: int) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(len(all_cases), 1, figsize=(11, 3.0 * len(all_cases)), constrained_layout=True)
    for ax, (speed, cases) in zip(np.atleast_1d(axes), all_cases.items()):
        for c in (cases[0], *cases[3:]):
            if c.tsa is None:
                continue
            amp = cm.order_amplitudes(c.tsa)
            orders = np.arange(len(amp))
            keep = (orders >= z - 6) & (orders <= 3 * z + 6)
            ax.semilogy(orders[keep], np.maximum(amp[keep], 1e-9), ".-", lw=0.7, ms=3, label=c.label)
        for h in (1, 2, 3):
            ax.axvspan(h * z - cm.SIDEBAND_ORDERS - 0.5, h * z + cm.SIDEBAND_ORDERS + 0.5, color="0.9", zorder=0)
        ax.set_title(f"{speed:g} r/min: order spectrum of the pinion TSA (last {cm.DEFAULT_TSA_REVOLUTIONS} "
                     f"revolutions); shaded: mesh harmonics and their +-{cm.SIDEBAND_ORDERS} sidebands", fontsize=9)
        ax.set_xlabel("pinion order")
        ax.set_ylabel("amplitude [m/s²]")
        ax.legend(fontsize=7, ncol=4)
    fig.savefig(png, dpi=100)
    plt.close(fig)


def _fmt_rev(v) -> str:
    return "—" if v is None else f"{v:.1f}"


def write_report(path: Path, figures: Path, results: dict, cfg: dict, command: str, config_label: str) -> None:
    """docs/condition_monitoring.md from the results (numbers and verdicts computed, not written by hand)."""
    rel = figures.name if figures.parent == path.parent else str(figures)
    rs = results["speeds"]
    settings = results["settings"]
    lines = [
        "# Condition monitoring: detecting a pinion root crack",
        "",
        f"Written by `{command}` (do not edit by hand; rerun it). Run time {results['wall_s']:.0f} s "
        f"wall, {results['cpu_s']:.0f} s of CPU (on a 2-core machine shared with other work, so the wall time "
        f"varies).",
        "",
        "The monitor (`gearbox-sim monitor`, live, and `gearbox-analyze condition FILE --json`, offline) computes per "
        "revolution of each shaft the indicators of the time-synchronous average (TSA) of a housing accelerometer "
        "(definitions in [the indicators](#indicators) below). This study asks whether they find a root crack on "
        "pinion tooth 0 (`faults.pinion_crack_severity`) and how fast.",
        "",
        "## Set-up",
        "",
        f"* Model: `{config_label}` (coupled case, input torque "
        f"{cfg['load']['input_torque']:g} N·m), sensors on (`sensors.enabled: true`, DAQ "
        f"{cfg['sensors']['daq_rate_hz']:g} Hz, the sensor defaults of [sensors.md](sensors.md)); offline runs "
        f"through the library (`solver/stream.Simulator`), no node."
        + (f" This preset rather than the calibrated default (`msg_configs/paper.yaml`, "
           f"{load_config()['load']['input_torque']:g} N·m), because a monitored gearbox runs under load; "
           "[model.md](model.md#the-load-decides-the-regime) gives what this study finds at the default."
           if config_label == STUDY_CONFIG_LABEL else ""),
        f"* Per speed (1000, 3000, 6000 r/min): healthy with noise seed {BASELINE_SEED} "
        f"({settings['baseline_revolutions']} pinion revolutions: the baseline), healthy with seed {CHECK_SEED} "
        f"({settings['check_revolutions']} revolutions: the false-alarm check, the same stretch of the same "
        f"dynamics with other accelerometer noise), healthy with seed {LATE_CHECK_SEED} "
        f"({settings['check_revolutions']} revolutions after {next(iter(rs.values()))['late_settle_revolutions']} of "
        f"settling: the *later* false-alarm check, a stretch of the healthy motion that starts where the baseline's "
        f"ends), and a crack of severity 0.1, 0.2 and 0.4 (seed {BASELINE_SEED}, "
        f"{settings['record_revolutions']} revolutions each); every run after {settings['settle_revolutions']} "
        f"revolutions of settling from the static equilibrium.",
        f"* Channel `{cm.DEFAULT_CHANNEL}` (the default: the pinion's drive-end housing, nearest the mesh); "
        f"revolutions from the pinion tachometer's TTL edges (edge timing within half a DAQ sample); "
        f"{cm.DEFAULT_POINTS_PER_REV['pinion']} points per pinion revolution; TSA over the last "
        f"{cm.DEFAULT_TSA_REVOLUTIONS} revolutions, so the first indicator row comes at pinion revolution "
        f"{_fmt_rev(next(iter(rs.values()))['first_row_revolution'])} of the record.",
        f"* Threshold of each indicator: mean + {cm.WARN_SIGMAS:g} σ of the healthy seed-{BASELINE_SEED} run's rows "
        f"(σ at least {cm.MIN_RELATIVE_SIGMA:g} of the mean). **Detected**: the first revolution whose indicator is "
        f"beyond its threshold. Goal: severity {GOAL_SEVERITY:g} detected within {GOAL_REVOLUTIONS} revolutions at "
        f"every speed.",
        "",
        "## Detection",
        "",
        "Pinion revolution (since the start of the record) of the first row beyond the healthy threshold, per "
        "indicator; — never within the record. *any*: the first over all indicators; *share*: the fraction of the "
        "case's rows with some indicator beyond (a detection that persists, or a sporadic one). *false alarms*: the "
        f"fraction of the healthy seed-{CHECK_SEED} rows beyond the threshold; *later*: the same on the later healthy "
        f"stretch (seed {LATE_CHECK_SEED}).",
        "",
        "| r/min | case | " + " | ".join(cm.INDICATORS) + " | any | share |",
        "| --- | --- | " + " | ".join("---" for _ in cm.INDICATORS) + " | --- | --- |",
    ]
    for speed, r in rs.items():
        fa = r["false_alarms"]
        lines.append(f"| {speed} | false alarms ({fa['rows']} rows) | " + " | ".join(
            f"{fa[n]:.2f}" for n in cm.INDICATORS) + f" | {fa['any']:.2f} | |")
        fa = r["late_false_alarms"]
        lines.append(f"| {speed} | false alarms, later ({fa['rows']} rows) | " + " | ".join(
            f"{fa[n]:.2f}" for n in cm.INDICATORS) + f" | {fa['any']:.2f} | |")
        for sev, d in r["detection"].items():
            lines.append(f"| {speed} | crack {sev} | " + " | ".join(_fmt_rev(d[n]) for n in cm.INDICATORS)
                         + f" | {_fmt_rev(d['any'])} | {d['share_any']:.2f} |")
    lines += ["", "Against the goal (severity 0.2 within 10 revolutions, by the first indicator to cross). Where the "
              "healthy spread of an indicator is below the floor of its σ (0.1 % of its mean: the simulation is "
              "deterministic and the sensor noise small), its threshold is the floor's and its detection rests on "
              "that choice; the second figure counts only the indicators with a spread of their own:", ""]
    for speed, r in rs.items():
        d = r["detection"][f"{GOAL_SEVERITY:g}"]
        floored = set(r["floored"])
        crossed = d["any"] is not None and d["any"] <= GOAL_REVOLUTIONS
        met = detected(r, d)
        best = min((n for n in cm.INDICATORS if d[n] is not None), key=lambda n: d[n], default=None)
        own = [n for n in cm.INDICATORS if n not in floored and d[n] is not None]
        first_own = min(own, key=lambda n: d[n], default=None)
        strict = (f"by an indicator with its own spread: {first_own} at revolution {d[first_own]:.1f}"
                  + ("" if d[first_own] <= GOAL_REVOLUTIONS else " (beyond the goal)")) if first_own else \
            "by an indicator with its own spread: none"
        if met:
            verdict = f"**met**, revolution {d['any']:.1f} ({best})"
        elif crossed:  # the healthy data crosses the thresholds as often: no evidence of the crack
            verdict = (f"**not met**: crossed at revolution {d['any']:.1f} ({best}), but the healthy data crosses "
                       f"too (false alarms above {FALSE_ALARM_LIMIT:.0%}), so that is no detection")
        else:
            verdict = "**not met**: " + ("not detected within the record" if d["any"] is None
                                         else f"first at revolution {d['any']:.1f}")
        lines.append(f"* {speed} r/min: " + verdict
                     + f"; {strict}; false alarms (any indicator) on healthy data {r['false_alarms']['any']:.2f}, "
                       f"on the later stretch {r['late_false_alarms']['any']:.2f}. "
                     + (f"Floored σ: {', '.join(sorted(floored, key=cm.INDICATORS.index))}." if floored else ""))
    lines += ["", *other_runs_section(rs)]
    lines += ["", "The healthy baselines (mean and σ of the seed-1 run's rows; *floor*: σ set by the floor):", "",
              "| r/min | " + " | ".join(cm.INDICATORS) + " |",
              "| --- | " + " | ".join("---" for _ in cm.INDICATORS) + " |"]
    for speed, r in rs.items():
        b = r["baseline"]
        lines.append(f"| {speed} | " + " | ".join(
            f"{b[n]['mean']:.4g} ± {b[n]['sigma']:.2g}" + (" (floor)" if n in r["floored"] else "")
            for n in cm.INDICATORS) + " |")
    for speed, r in results.get("long_tsa", {}).items():
        revs = r["revolutions"]
        lines += ["", f"Where the goal is missed ({speed} r/min), the same with a TSA of {r['tsa_revolutions']} "
                      f"revolutions (baseline {revs[0]}, false-alarm checks {revs[1]} each, the later one after "
                      f"{r['late_settle_revolutions']} revolutions of settling, each crack {revs[2]} revolutions): a "
                      f"slower detector, whose first row comes only after {r['tsa_revolutions']} revolutions, so it "
                      f"cannot meet the goal by construction; it asks whether the crack is there to be found (read "
                      f"its crossings against the later stretch's false alarms):", "",
                  "| case | " + " | ".join(cm.INDICATORS) + " | any | share |",
                  "| --- | " + " | ".join("---" for _ in cm.INDICATORS) + " | --- | --- |"]
        for label, key in (("false alarms", "false_alarms"), ("false alarms, later", "late_false_alarms")):
            fa = r[key]
            lines.append(f"| {label} ({fa['rows']} rows) | " + " | ".join(f"{fa[n]:.2f}" for n in cm.INDICATORS)
                         + f" | {fa['any']:.2f} | |")
        for sev, d in r["detection"].items():
            lines.append(f"| crack {sev} | " + " | ".join(_fmt_rev(d[n]) for n in cm.INDICATORS)
                         + f" | {_fmt_rev(d['any'])} | {d['share_any']:.2f} |")
    lines += ["", *tsa_length_section(rs), "", *signature_section(rs), "", *toothwise_section(rs), "",
              *robust_section(rs)]
    lines += ["", "## Indicator distributions", ""]
    for speed in rs:
        lines.append(f"![indicators at {speed} r/min]({rel}/indicators_{float(speed):.0f}rpm.png)")
        lines.append("")
    lines += ["Means per case:", "", "| r/min | case | " + " | ".join(cm.INDICATORS) + " |",
              "| --- | --- | " + " | ".join("---" for _ in cm.INDICATORS) + " |"]
    for speed, r in rs.items():
        for label, m in r["means"].items():
            lines.append(f"| {speed} | {label} | " + " | ".join(f"{m[n]:.4g}" for n in cm.INDICATORS) + " |")
    lines += ["", "## Mesh sidebands", "",
              f"![order spectra of the pinion TSA]({rel}/sidebands.png)", "",
              "## Run-up order map with a crack", "",
              f"Run-up {RUNUP_RPM[0]:g} → {RUNUP_RPM[1]:g} r/min in {results['runup']['seconds']:g} s (simulated) with "
              f"a crack of severity {RUNUP_SEVERITY:g}; per pinion revolution the order spectrum of the resampled "
              f"accelerometer (512 points per revolution), via the pinion tachometer "
              f"(`gearbox-analyze order FILE --out F.png` draws the same from a recording).", "",
              f"![run-up order map]({rel}/{results['runup']['png']})", "",
              "## Where detection fails, and why", ""]
    lines += failure_notes(rs, results.get("long_tsa", {}))
    lines += ["", "## Indicators", "", *indicator_definitions()]
    path.write_text("\n".join(lines) + "\n")


SIGNATURE_ABOVE_FLOOR = 2.0  # a crack's signature counts as measured where it is this many times the healthy floor


def signature_estimate(rs: dict, channel: str | None = None, label: str = f"crack {GOAL_SEVERITY:g}") -> dict:
    """The crack's signature at the speeds between the lowest and the highest, from the power law in speed through
    those two (an estimate, said so where it is used); ``channel`` None: the monitor's."""
    def sig(speed):
        got = rs[speed]["signature"] if channel is None else rs[speed]["signature"]["channels"][channel]
        return got["cases"][label]["peak_window_rms"]

    speeds = sorted(rs, key=float)
    lo, hi = speeds[0], speeds[-1]
    exponent = float(np.log(sig(hi) / sig(lo)) / np.log(float(hi) / float(lo)))
    return {"exponent": exponent, "from": [lo, hi],
            "at": {sp: float(sig(lo) * (float(sp) / float(lo)) ** exponent) for sp in speeds[1:-1]}}


def _late_label(sig: dict) -> str:
    return next(lb for lb in sig["cases"] if lb.startswith("healthy"))


def signature_section(rs: dict) -> list[str]:
    first = next(iter(rs.values()))["signature"]
    m = first["revolutions"]
    late = _late_label(first)
    goal = f"crack {GOAL_SEVERITY:g}"
    lines = ["### The crack's signature against the motion's non-synchronous part", "",
             f"In the band of the difference signal (what FM4 sees) on `{cm.DEFAULT_CHANNEL}`: *non-synchronous*: "
             f"RMS of the baseline run's revolutions less their mean, the part a TSA of K revolutions only attenuates "
             f"(by √K where it is broadband, better where it is a few tones); *broadband floor*: what two "
             f"{m}-revolution means of it would then differ by, √(2/{m}) times it; then the largest tooth window's "
             f"RMS (23 windows a revolution) of the difference signal of (a case's mean revolution − the "
             f"baseline's), means over {m} revolutions each. For the later healthy stretch this is what two "
             f"{m}-revolution means of healthy motion do differ by (the floor of this measurement); for a crack it "
             f"is its signature where it stands above that floor (window: the tooth window where it peaks; the "
             f"crack is on tooth 0, which meshes near the tachometer's angle 0). m/s²:", "",
             "| r/min | non-synchronous | broadband floor | " + " | ".join(first["cases"]) + " |",
             "| --- | --- | --- | " + " | ".join("---" for _ in first["cases"]) + " |"]
    for speed, r in rs.items():
        sig = r["signature"]
        lines.append(f"| {speed} | {sig['nonsync_rms']:.3g} | {sig['nonsync_rms'] * np.sqrt(2.0 / m):.3g} | "
                     + " | ".join(f"{v['peak_window_rms']:.3g} (window {v['window']})" for v in sig["cases"].values())
                     + " |")
    for speed, r in rs.items():
        sig = r["signature"]
        floor = sig["cases"][late]["peak_window_rms"]
        ratio = sig["cases"][goal]["peak_window_rms"] / floor
        lines += ["", f"* {speed} r/min: severity {GOAL_SEVERITY:g}'s difference from the baseline is {ratio:.2g} "
                  f"times the healthy floor" + (" (measured)." if ratio >= SIGNATURE_ABOVE_FLOOR else
                                           f": below {SIGNATURE_ABOVE_FLOOR:g} times, so not measured here.")
                  + f" The healthy floor is {floor / (sig['nonsync_rms'] * np.sqrt(2.0 / m)):.2g} of the broadband "
                  f"one" + (": the non-synchronous part averages out about as broadband noise does (√K)." if
                            floor > 0.5 * sig['nonsync_rms'] * np.sqrt(2.0 / m) else
                            ": the non-synchronous part averages out much faster than √K (a few non-synchronous "
                            "tones, not broadband).")]
    est = signature_estimate(rs)
    k = GOAL_REVOLUTIONS - 1
    for speed, s_est in est["at"].items():
        sig = rs[speed]["signature"]
        if sig["cases"][goal]["peak_window_rms"] >= SIGNATURE_ABOVE_FLOOR * sig["cases"][late]["peak_window_rms"]:
            continue
        averaging = sig["cases"][late]["peak_window_rms"] / (sig["nonsync_rms"] * np.sqrt(2.0 / m))
        lines += ["", f"At {speed} r/min the power law in speed through the {est['from'][0]} and {est['from'][1]} "
                  f"r/min signatures of severity {GOAL_SEVERITY:g} (exponent {est['exponent']:.2f}) puts it near "
                  f"{s_est:.2g} m/s² (an estimate), against {sig['nonsync_rms']:.3g} m/s² of non-synchronous "
                  f"vibration in the same band. A TSA of {k} revolutions (the longest whose first row comes by "
                  f"revolution {GOAL_REVOLUTIONS}) leaves about {sig['nonsync_rms'] / np.sqrt(k):.3g} m/s² of it, "
                  f"{sig['nonsync_rms'] / np.sqrt(k) / s_est:.0f} times the signature (scaled by the measured "
                  f"averaging instead, the healthy floor over the broadband one, {averaging:.2g}: "
                  f"{averaging * sig['nonsync_rms'] / np.sqrt(k) / s_est:.0f} times); bringing it to a third of "
                  f"the signature would take about {(3.0 * sig['nonsync_rms'] / s_est) ** 2:.1g} revolutions at √K "
                  f"({(3.0 * averaging * sig['nonsync_rms'] / s_est) ** 2:.1g} at the measured averaging). The "
                  f"other accelerometers (the same estimate, channel by channel):", "",
                  "| channel | " + " | ".join(f"signature at {sp} r/min" for sp in est["from"])
                  + " | exponent | estimate | non-synchronous | ratio |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for ch, got in sig["channels"].items():
            e = signature_estimate(rs, ch)
            lo, hi = (rs[sp]["signature"]["channels"][ch]["cases"][goal]["peak_window_rms"] for sp in e["from"])
            lines.append(f"| `{ch}` | {lo:.3g} | {hi:.3g} | {e['exponent']:.2f} | {e['at'][speed]:.3g} | "
                         f"{got['nonsync_rms']:.3g} | {got['nonsync_rms'] / e['at'][speed]:.0f} |")
    return lines


def robust_section(rs: dict) -> list[str]:
    lines = ["### A robust threshold, tried", "",
             f"The monitor's indicators against median + {cm.WARN_SIGMAS:g} × {MAD_SIGMA} MAD of the baseline rows "
             f"(MAD: median absolute deviation; the same floor of {cm.MIN_RELATIVE_SIGMA:g} of the median), any "
             "indicator beyond:", "",
             "| r/min | false alarms | false alarms, later | crack: first revolution (share) |",
             "| --- | --- | --- | --- |"]
    for speed, r in rs.items():
        t = r["robust"]
        fa = list(t["false_alarms"].values())
        lines.append(f"| {speed} | {fa[0]:.2f} | {fa[1]:.2f} | " + "; ".join(
            f"{sev}: {_fmt_rev(d['first'])} ({d['share']:.2f})" for sev, d in t["detection"].items()) + " |")
    for speed, r in rs.items():
        worst = max(r["robust"]["false_alarms"].values())
        like_healthy = [sev for sev, d in r["robust"]["detection"].items()
                        if d["first"] is not None and d["share"] <= worst]
        if like_healthy:
            lines += ["", f"At {speed} r/min severity {', '.join(like_healthy)} crosses the robust threshold no more "
                          f"often than healthy motion does (share at most the healthy {worst:.2f}): not a detection."]
    return lines


def other_runs_section(rs: dict) -> list[str]:
    labels = list(next(iter(rs.values()))["other_runs"])
    lines = [f"Severity {GOAL_SEVERITY:g} on other runs (the same baseline; first revolution beyond, and the share "
             "of the run's rows beyond):", "",
             "| r/min | " + " | ".join(labels) + " |", "| --- | " + " | ".join("---" for _ in labels) + " |"]
    for speed, r in rs.items():
        lines.append(f"| {speed} | " + " | ".join(f"{_fmt_rev(d['any'])} ({d['share_any']:.2f})"
                                                 for d in r["other_runs"].values()) + " |")
    return lines


def tsa_length_section(rs: dict) -> list[str]:
    first = next(iter(rs.values()))["tsa_lengths"]
    lines = ["### The TSA's length", "",
             f"The monitor's indicators again with a TSA of K = {min(first, key=int)}–{max(first, key=int)} "
             f"revolutions (the lengths whose first row comes by about revolution {GOAL_REVOLUTIONS}), from the "
             "same runs' resampled revolutions, with the baseline, thresholds and verdict as above. A longer average "
             "leaves less of the motion's non-synchronous part, so a crack stands out sooner where that part is a "
             "few tones; but it also narrows the healthy spread, until slow beats of the healthy motion (the wheel's "
             "orders drifting against the pinion's revolutions) cross it on the later stretch. The monitor's "
             f"default is K = {cm.DEFAULT_TSA_REVOLUTIONS}. Per case the first revolution of its detection (the "
             "share of its rows beyond), and the healthy checks' false alarms (any indicator):", "",
             "| r/min | K | first row | false alarms | later | " + " | ".join(f"crack {s:g}" for s in SEVERITIES)
             + " | goal |",
             "| --- | --- | --- | --- | --- | " + " | ".join("---" for _ in SEVERITIES) + " | --- |"]
    for speed, r in rs.items():
        for k, t in r["tsa_lengths"].items():
            mark = " (default)" if int(k) == cm.DEFAULT_TSA_REVOLUTIONS else ""
            lines.append(f"| {speed} | {k}{mark} | {_fmt_rev(t['first_row_revolution'])} | "
                         f"{t['false_alarms']['any']:.2f} | {t['late_false_alarms']['any']:.2f} | "
                         + " | ".join(f"{_fmt_rev(d['any'])} ({d['share_any']:.2f})" for d in t["detection"].values())
                         + f" | {'met' if t['meets'] else '—'} |")
    lines += ["", "Speeds where the goal is met, per K: " + "; ".join(
        f"{k}: " + (", ".join(sp for sp, r in rs.items() if r["tsa_lengths"][k]["meets"]) or "none")
        for k in first) + "."]
    return lines


def toothwise_section(rs: dict) -> list[str]:
    goal = f"{GOAL_SEVERITY:g}"
    better = [sp for sp, r in rs.items()
              if r["toothwise"]["detection"][goal]["share"] > r["detection"][goal]["share_any"]]
    verdict = (f"At severity {goal} it crosses in more of the rows than the monitor's indicators at "
               f"{', '.join(better)} r/min" if better else
               f"Not a monitor column: at severity {goal} it crosses in no more of the rows than the monitor's "
               f"indicators at any speed")
    lines = ["### A tooth-wise indicator, tried", "",
             f"Per revolution, on the TSA of the last {cm.DEFAULT_TSA_REVOLUTIONS} revolutions: the difference "
             "signal's mean square in each of the 23 tooth windows, the largest over the median (blind: it does not "
             "know which tooth), against the healthy baseline's mean + 3 σ. " + verdict + ":", "",
             "| r/min | baseline | false alarms | false alarms, later | crack: first revolution (share) |",
             "| --- | --- | --- | --- | --- |"]
    for speed, r in rs.items():
        t = r["toothwise"]
        fa = list(t["false_alarms"].values())
        lines.append(f"| {speed} | {t['mean']:.3g} ± {t['sigma']:.2g} | {fa[0]:.2f} | {fa[1]:.2f} | " + "; ".join(
            f"{sev}: {_fmt_rev(d['first'])} ({d['share']:.2f})" for sev, d in t["detection"].items()) + " |")
    return lines


def failure_notes(rs: dict, long_tsa: dict | None = None) -> list[str]:
    """The honest part: where a case was missed or the false-alarm rate is high, computed from the results."""
    long_tsa = long_tsa or {}
    notes = []
    for speed, r in rs.items():
        missed = [sev for sev, d in r["detection"].items() if not detected(r, d)]
        fa = r["false_alarms"]["any"]
        if missed:
            why = ""
            est = signature_estimate(rs)["at"].get(speed) if len(rs) > 2 else None
            if est is not None and f"{GOAL_SEVERITY:g}" in missed:
                left = r["signature"]["nonsync_rms"] / np.sqrt(GOAL_REVOLUTIONS - 1)
                per_channel = {ch: got["nonsync_rms"] / np.sqrt(GOAL_REVOLUTIONS - 1)
                               / signature_estimate(rs, ch)["at"][speed]
                               for ch, got in r["signature"]["channels"].items()}
                best = min(per_channel, key=per_channel.get)
                best_ratio = per_channel[best]
                why = (f" Why: the crack's synchronous signature (about {est:.2g} m/s², estimated) is "
                       f"{left / est:.0f} times below what a {GOAL_REVOLUTIONS - 1}-revolution TSA leaves of the "
                       f"{r['motion'][next(iter(r['motion']))]} motion's non-synchronous vibration ({left:.3g} m/s²; "
                       f"[the signature](#the-cracks-signature-against-the-motions-non-synchronous-part)). The best "
                       f"other accelerometer, `{best}`, leaves {best_ratio:.0f} times; the tooth-wise indicator and "
                       f"the robust threshold tried below work on the same TSA and do not change the ratio.")
            notes.append(f"* {speed} r/min: severity {', '.join(missed)} not detected within {GOAL_REVOLUTIONS} "
                         f"revolutions." + why)
        fa_any = r["false_alarms"]["any"]
        sporadic = [sev for sev, d in r["detection"].items() if d["any"] is not None and sev not in missed
                    and d["share_any"] < max(0.5, 3 * fa_any)]
        if sporadic:
            shares = ", ".join(f"{r['detection'][sev]['share_any']:.0%}" for sev in sporadic)
            notes.append(f"* {speed} r/min: severity {', '.join(sporadic)} crossed a threshold, but in only "
                         f"{shares} of its rows (healthy: {fa_any:.0%}): an intermittent detection; a monitor that "
                         f"waits for several alarms in a row would raise it later or not at all.")
        if fa > 0.05:
            worst = max(cm.INDICATORS, key=lambda n: r["false_alarms"][n])
            notes.append(f"* {speed} r/min: {fa:.0%} of the healthy check rows raise some indicator (most: {worst}, "
                         f"{r['false_alarms'][worst]:.0%}): with eight one-sided 3 σ thresholds from "
                         f"{r['rows'][next(iter(r['rows']))]} correlated rows (consecutive TSAs share "
                         f"{cm.DEFAULT_TSA_REVOLUTIONS - 1} of their {cm.DEFAULT_TSA_REVOLUTIONS} revolutions), the "
                         f"thresholds are themselves uncertain.")
        late = r["late_false_alarms"]["any"]
        if late > max(0.05, 2 * fa):
            notes.append(f"* {speed} r/min: on the later healthy stretch {late:.0%} of the rows raise some indicator "
                         f"(the same stretch with other noise: {fa:.0%}): the baseline has not seen all of the "
                         f"healthy motion, and the false-alarm rate on one stretch understates it.")
    for speed, r in long_tsa.items():
        late, fa = r["late_false_alarms"]["any"], r["false_alarms"]["any"]
        notes.append(f"* {speed} r/min, TSA of {r['tsa_revolutions']}: the cracks raise an indicator in "
                     + ", ".join(f"{d['share_any']:.0%}" for d in r["detection"].values())
                     + f" of their rows (severity {', '.join(r['detection'])}), but so does {late:.0%} of the later "
                     f"healthy stretch (the same stretch with other noise: {fa:.0%})"
                     + (": these crossings are not evidence of the crack; the longer average finds the baseline's "
                        "stretch of the motion, not the fault." if late >= 0.5 * min(
                            d["share_any"] for d in r["detection"].values()) else "."))
    if not notes:
        notes.append("* No case was missed and no healthy rate exceeded 5 %.")
    notes += [
        "* The motion (the paper study's classifier on each healthy run's Poincaré points of the DTE): "
        + "; ".join(f"{speed} r/min {r['motion'][next(iter(r['motion']))]}" for speed, r in rs.items())
        + ". The default operating point is an impacting regime (the coupled speed sweep of "
        "[paper_reproduction.md](paper_reproduction.md) gives the motion at every speed). Where the motion is not "
        "periodic in the shaft angle, the TSA does not converge, its indicators scatter from revolution to "
        "revolution, the healthy spread (and so the threshold) is wide, and a small crack's change hides in it.",
        "* The healthy baseline and both checks are runs of one machine at one load: the first check differs from "
        "the baseline only in the sensor noise (the noise's share of the spread), the later one also in the stretch "
        "of the motion; neither measures the spread between machines, loads or runs.",
        "* The tachometer's TTL edge is known only to within half a DAQ sample. Timing the revolutions by the shaft "
        "angle instead (`--edge-timing encoder`) changes the healthy spread of FM4 "
        + ", ".join(f"at {speed} r/min from {r['spread']['fm4']:.3g} to {r['encoder_spread']['fm4']:.3g}"
                    for speed, r in rs.items())
        + " (standard deviations of the baseline rows): the edge timing is "
        + ("not what limits the thresholds." if all(
            abs(r['encoder_spread']['fm4'] - r['spread']['fm4']) < 0.2 * r['spread']['fm4'] for r in rs.values())
           else "a part of what sets the thresholds."),
    ]
    return notes


def indicator_definitions() -> list[str]:
    return [
        "Per revolution of a shaft with z teeth, on the TSA of its last K order-resampled revolutions "
        f"(K = {cm.DEFAULT_TSA_REVOLUTIONS}, {cm.DEFAULT_POINTS_PER_REV['pinion']} points per pinion revolution, "
        f"{cm.DEFAULT_POINTS_PER_REV['wheel']} per wheel revolution); A(o) is the amplitude of shaft order o in the "
        "TSA's spectrum (Stewart 1977; Zakrajsek, Townsend & Decker 1993, NASA TM-106032):",
        "",
        "| indicator | definition |",
        "| --- | --- |",
        "| rms | root mean square of the TSA |",
        "| kurtosis | m4 / m2² of the TSA (central moments; 3 for Gaussian noise) |",
        "| fm0 | peak-to-peak of the TSA over the sum of the mesh harmonics' amplitudes A(h z), h = 1, 2, … below the "
        "Nyquist order |",
        f"| fm4 | kurtosis of the difference signal: the TSA without order 0, shaft orders 1–{cm.LOW_SHAFT_ORDERS}, "
        "every mesh harmonic h z and its first-order sidebands h z ± 1 |",
        f"| na4 | the residual signal (the TSA without order 0, shaft orders 1–{cm.LOW_SHAFT_ORDERS} and every mesh "
        "harmonic; its sidebands kept): its 4th central moment over the square of the mean residual variance of the "
        "revolutions indicated so far (Zakrajsek's running normalisation) |",
        f"| sideband_h | Σ over k = 1–{cm.SIDEBAND_ORDERS} of A(h z − k) + A(h z + k), over A(h z), for the mesh "
        "harmonics h = 1, 2, 3 |",
        "",
        f"Levels of `gearbox/health_status`: WARN beyond mean + {cm.WARN_SIGMAS:g} σ, ERROR beyond mean + "
        f"{cm.ERROR_SIGMAS:g} σ of the healthy baseline (learned from each shaft's first "
        f"{cm.DEFAULT_BASELINE_REVOLUTIONS} indicator revolutions, or `--baseline FILE.mcap`).",
    ]


def reproduce(out: Path, cfg: dict, quick: bool = False, log=print, command: str = "",
              config_label: str = STUDY_CONFIG_LABEL) -> Path:
    """Run the study on ``cfg`` (named ``config_label`` in the report) and write its figures and report."""
    out = Path(out)
    results = run_study(cfg, out, quick=quick, log=log)
    report = out.parent / "condition_monitoring.md" if out.name == "condition_monitoring" else \
        out / "condition_monitoring.md"
    write_report(report, out, results, cfg, command or f"gearbox-sim condition-study --out {out}", config_label)
    import json

    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False))
    if log:
        log(f"wrote {report} and {len(list(out.glob('*.png')))} figures in {out} ({results['wall_s']:.0f} s)")
    return report

