"""The calibration of the paper's open choices: the new sweep parameters, the scoring on grids whose answer is
known, the in-process studies against their recordings, a resumed calibration against an uninterrupted one, the
presets, and bad ranges."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from gearbox_sim_node import signals as sg
from gearbox_sim_node.studies import calibrate as cal
from gearbox_sim_node.studies import paper
from gearbox_sim_node.analysis.recording import read_recording
from gearbox_sim_node.analysis.sweep_analysis import classify_sweep
from gearbox_sim_node.model.config import ConfigError, load_config
from gearbox_sim_node.model.gear import GearPairGeometry
from gearbox_sim_node.studies.sweep import StopFlag, make_spec, run_block, run_sweep, sweep_step_points

CONFIGS = Path(__file__).resolve().parents[1] / "msg_configs"


def _record_window(cfg, parameter, values, speed=3000.0, settle=40, record=20):
    spec = make_spec(cfg, parameter, values, speed, settle, record)
    return spec, run_block(cfg, spec, list(range(len(values))))


def test_input_torque_sweep_scales_the_static_mesh_force():
    """Below tooth separation the mean mesh force is the static one, T / r_b1 along the line of action (divided by
    cos beta_b for the helical contact normal): it must follow the swept torque."""
    cfg = load_config(None, ["model.case=tooth_only"])
    spec, block = _record_window(cfg, "input_torque", [50.0, 100.0], speed=1000.0)
    g = GearPairGeometry.from_config(cfg["gears"])
    means = [float(np.mean(st.chunk.channel("mesh_force"))) for st in block.steps]
    assert means[1] / means[0] == pytest.approx(2.0, rel=0.02)
    static = 100.0 / g.base_radii[0] / np.cos(g.base_helix_angle)
    assert means[1] == pytest.approx(static, rel=0.05)


@pytest.mark.parametrize("parameter, low, high", [("mesh_damping_ratio", 0.01, 0.10),
                                                  ("rayleigh_damping_ratio", 0.005, 0.05),
                                                  ("bearing_damping", 300.0, 3000.0)])
def test_more_damping_means_less_vibration(parameter, low, high):
    """Each damping the calibration sweeps reaches the model: the dynamic part of the DTE shrinks as it grows
    (the linear regime, 100 N m, near the first mesh resonance, where damping sets the amplitude)."""
    cfg = load_config(None, ["load.input_torque=100"])
    ptp = {}
    for v in (low, high):
        _, block = _record_window(cfg, parameter, [v], speed=7400.0, settle=150, record=30)
        ptp[v] = float(np.ptp(block.steps[0].chunk.channel("dte")))
    assert ptp[high] < ptp[low]


def test_te_amplitude_sweep_scales_the_forced_response():
    cfg = load_config(None, ["load.input_torque=100"])
    ptp = []
    for v in (7.05, 14.1):
        _, block = _record_window(cfg, "te_amplitude_um", [v], speed=2000.0, settle=150, record=30)
        ptp.append(float(np.ptp(block.steps[0].chunk.channel("dte"))))
    assert ptp[1] > 1.5 * ptp[0]  # linear below separation: the excitation doubles


def test_bearing_clearance_sweep_moves_the_loaded_journals_by_the_change():
    """Outside its clearance a bearing is a linear spring on x - b1 (Eq. 21), and its load is set by statics (the
    torsion is free, so the mesh force is the torque's): where the journals never enter the clearance (100 N m),
    a smaller clearance moves each loaded axis of each journal by the change, toward the centre, and leaves the
    motion otherwise the same. To 1 % of the change: with the bearings' tilt and axial stiffness a shaft is
    statically indeterminate, so moving its journals moves the load split a little (0.3 % here)."""
    cfg = load_config(None, ["load.input_torque=100", "model.case=uncoupled"])
    wide, narrow = (_record_window(cfg, "bearing_clearance_um", [v], speed=2000.0, settle=100, record=20)[1]
                    .steps[0].chunk for v in (6.0, 3.0))
    checked = 0
    for b in sg.BEARING_NAMES:
        for axis in ("x", "y", "z"):
            a, n = wide.channel(f"{b}_{axis}"), narrow.channel(f"{b}_{axis}")
            assert np.min(np.abs(a)) > 6e-6  # never inside the clearance
            shift = np.sign(np.mean(a)) * 3e-6
            np.testing.assert_allclose(a - n, shift, atol=1e-2 * abs(shift))
            checked += 1
    assert checked == 12


def test_mesh_stiffness_amplitude_sweep_scales_the_waveform_about_its_mean():
    cfg = load_config(None, ["load.input_torque=100", "model.case=tooth_only"])
    k6, k3 = (_record_window(cfg, "mesh_stiffness_amplitude", [v], speed=2000.0, settle=20, record=10)[1]
              .steps[0].chunk.channel("mesh_stiffness") for v in (6e7, 3e7))
    mean = cfg["mesh"]["stiffness_mean"]
    np.testing.assert_allclose(k3 - mean, 0.5 * (k6 - mean), rtol=1e-9, atol=1e-6 * mean)
    assert np.ptp(k6) > 0.9 * 2 * 6e7  # the amplitude is (max - min) / 2


def test_te_phase_sweep_half_a_period_reverses_the_forced_response():
    """With a constant mesh stiffness and the teeth in contact (100 N m, below separation) the model is linear and
    time-invariant under the transmission error: turning its phase by 180 degrees reverses the steady response
    about the static deflection."""
    cfg = load_config(None, ["load.input_torque=100", "model.case=tooth_only", "mesh.stiffness_amplitude=0"])
    c0, c180 = (_record_window(cfg, "te_phase_deg", [v], speed=2000.0, settle=200, record=20)[1].steps[0].chunk
                for v in (0.0, 180.0))
    d0, d180 = c0.channel("dte"), c180.channel("dte")
    assert np.all(c0.channel("contact_state") == 1) and np.all(c180.channel("contact_state") == 1)
    static = 0.5 * (np.mean(d0) + np.mean(d180))
    np.testing.assert_allclose(d180 - static, -(d0 - static), atol=2e-3 * np.ptp(d0))
    assert np.ptp(d0) > 1e-6


def test_the_phase_stage_runs_the_grid_at_phase_zero_and_each_point_at_its_phase():
    """The grid's points carry no phase and run at phi_1 = 0 whatever the config holds, so the tasks of a search
    stay valid when the default's phase moves; a phased point sets its own."""
    for config in (CONFIGS / "paper.yaml", CONFIGS / "paper_10Nm.yaml"):
        grid_point = {"input_torque": 1.0, "mesh_damping_ratio": 0.05, "rayleigh_damping_ratio": 0.02}
        assert load_config(config, cal.prescreen_overrides() + cal.point_overrides(grid_point))["mesh"]["te_phase"] == 0
        phased = grid_point | {"te_phase_deg": 135.0}
        cfg = load_config(config, cal.prescreen_overrides() + cal.point_overrides(phased))
        assert cfg["mesh"]["te_phase"] == pytest.approx(0.75 * math.pi, rel=1e-12)
    assert cal.base_digest(CONFIGS / "paper.yaml", cal.prescreen_overrides()) == \
        cal.base_digest(CONFIGS / "paper.yaml", cal.prescreen_overrides(["mesh.te_phase=0.0"]))
    assert cal.PHASES_DEG[0] == 0.0 and len(set(cal.PHASES_DEG)) == len(cal.PHASES_DEG) == 8


def test_every_other_reading_of_the_paper_is_a_valid_model():
    """Each point of the calibration's other open choices loads, with the chosen value where it belongs."""
    best = {"input_torque": 1.392, "mesh_damping_ratio": 0.055, "rayleigh_damping_ratio": 0.02811}
    points = cal.sensitivity_points(best)
    assert len(points) == sum(len(pairs) for pairs in cal.SENSITIVITY.values())
    for p in points:
        cfg = load_config(None, cal.point_overrides(p))
        assert cfg["load"]["input_torque"] == 1.392
    waveforms = {load_config(None, cal.point_overrides(p))["mesh"]["stiffness_waveform"] for p in points}
    assert waveforms == {"helical", "harmonic", "rectangular"}
    flanks = {load_config(None, cal.point_overrides(p))["gears"]["drive_direction"] for p in points}
    assert flanks == {1, -1}


@pytest.mark.parametrize("parameter, value, fragment", [
    ("input_torque", -1.0, "load.input_torque"),
    ("mesh_damping_ratio", -0.1, "mesh.damping_ratio"),
    ("rayleigh_damping_ratio", 5.0, "shafts.rayleigh_damping_ratio"),
    ("bearing_clearance_um", -1.0, "bearings.radial_clearance"),
    ("mesh_stiffness_amplitude", 7e8, "mesh.stiffness_amplitude"),
    ("te_phase_deg", 400.0, "mesh.te_phase")])
def test_bad_values_of_the_new_parameters_are_refused(parameter, value, fragment):
    with pytest.raises(ConfigError, match=fragment.replace(".", r"\.")):
        make_spec(load_config(), parameter, [value], None, 10, 10)


def test_in_process_classification_equals_the_recordings(tmp_path):
    """The calibration's in-process studies read the same Poincare points, scales and motions as the recording
    of the same sweep."""
    cfg = load_config(None, ["load.input_torque=10"])
    spec = make_spec(cfg, "speed_rpm", [2000.0, 3800.0, 4000.0, 6000.0], None, 60, 40)
    out = tmp_path / "s.mcap"
    run_sweep(cfg, spec, out, workers=1, progress=False, steps_per_block=2)
    from_file = classify_sweep(read_recording(out))
    steps = sweep_step_points(cfg, spec, steps_per_block=2)
    from gearbox_sim_node.analysis.sweep_analysis import classify_steps, recorded_step_points

    recorded = recorded_step_points(read_recording(out))
    for a, b in zip(steps, recorded):
        assert np.array_equal(a.points, b.points) and np.array_equal(a.scale, b.scale)
    in_process = classify_steps(steps, "speed_rpm", "r/min")
    assert [r["motion"] for r in in_process["steps"]] == [r["motion"] for r in from_file["steps"]]


def _row(stage, point, key, motions, speeds, parameter="speed_rpm", peak=1e-6, settings=cal.Settings()):
    steps = [{parameter: v, "speed_rpm": v if parameter == "speed_rpm" else 4000.0, "motion": m}
             for v, m in zip(speeds, motions)]
    res = {"parameter": parameter, "unit": "", "steps": steps, "intervals": []}
    task = cal.Task(stage, tuple(sorted(point.items())), key, settings)
    return task.id, {"id": task.id, "results": {f"{t:g}": res for t in cal.TOLERANCES}, "dte_peak": peak}


PARAMETER_SWEEPS = {"fig12_backlash": ("backlash_um", np.linspace(0.2, 8.0, 40)),
                    "fig14_mesh_stiffness": ("mesh_stiffness_scale", np.linspace(0.2, 6.0, 40)),
                    "fig16_bearing_stiffness": ("bearing_stiffness_scale", np.geomspace(0.01, 10.0, 40)),
                    "fig18_radial": ("bearing_radial_stiffness_scale", np.geomspace(0.01, 10.0, 40)),
                    "fig18_axial": ("bearing_axial_stiffness_scale", np.geomspace(0.01, 10.0, 40))}


def _prescreen_done(point, coupled, uncoupled, tooth, speeds, parameter_motion=lambda key, v: "period-1"):
    """Task rows of a pre-screened point: the three speed sweeps as given, the parameter sweeps from
    ``parameter_motion`` (the radial case's DTE peak above the axial one's)."""
    done = {}
    for key, motions in (("fig09_coupled", coupled), ("fig08_uncoupled", uncoupled), ("fig07_tooth_only", tooth)):
        i, r = _row("prescreen", point, key, motions, speeds)
        done[i] = r
    for key, (name, values) in PARAMETER_SWEEPS.items():
        i, r = _row("prescreen", point, key, [parameter_motion(key, v) for v in values], list(values), name,
                    peak=2e-6 if key == "fig18_radial" else 1e-6)
        done[i] = r
    return done


def test_scoring_a_point_where_the_claims_must_agree():
    """Sweeps built to say what the paper says: the coupled speed sweep chaotic from 1500, period-3 at 3900, chaos
    at 3000, 4000 and 4900, period-3 at 6000, period-2 at 7400, period-1 at 1000 and 8000; uncoupled chaotic later
    and narrower; the backlash sweep period-2 at 1.8 um and chaotic at 3 um: every such claim agrees."""
    speeds = [1000.0, 1500.0, 2500.0, 3000.0, 3900.0, 4000.0, 4900.0, 6000.0, 7400.0, 8000.0]
    coupled = ["period-1", "chaotic", "chaotic", "chaotic", "period-3", "chaotic", "chaotic", "period-3",
               "period-2", "period-1"]
    uncoupled = ["period-1", "period-1", "chaotic", "period-1", "period-1", "period-1", "period-1", "period-1",
                 "period-1", "period-1"]

    def backlash(key, v):
        if key != "fig12_backlash":
            return "period-1"
        return "period-2" if abs(v - 1.8) < 0.1 else "chaotic" if abs(v - 3.0) < 0.1 else "period-1"

    point = {"input_torque": 10.0, "mesh_damping_ratio": 0.05, "rayleigh_damping_ratio": 0.02}
    s = cal.score("prescreen", point, _prescreen_done(point, coupled, uncoupled, ["period-1"] * 10, speeds,
                                                      backlash))
    verdicts = {c[0]: c[2] for c in s.checks}
    speed_claims = [k for k in verdicts if k.startswith(("Figures 7–9", "Figures 10–11"))]
    assert len(speed_claims) == 10 and all(verdicts[k] is True for k in speed_claims)
    assert verdicts["Figures 12–13: b = 1.8 um: paper period-2"] is True
    assert verdicts["Figures 12–13: b = 3 um: paper chaotic"] is True
    assert verdicts["Figure 18: the radial case reaches the larger displacement"] is True
    assert s.total == 24 and s.borderline == []


def test_scoring_a_point_where_the_claims_must_not_agree():
    """Everything period-1: no chaos anywhere, so the chaos claims are not comparable or disagree; the period-1
    claims (1000 and 8000 r/min, b0 = 0.6 and 6 um, s <= 2.8 and s = 1, r = 0.1 and 1) and the radial-axial one
    agree, nothing else."""
    speeds = list(np.linspace(100, 8000, 12))
    point = {"input_torque": 100.0, "mesh_damping_ratio": 0.07, "rayleigh_damping_ratio": 0.02}
    p1 = ["period-1"] * len(speeds)
    s = cal.score("prescreen", point, _prescreen_done(point, p1, p1, p1, speeds))
    assert s.score == 9
    verdicts = {c[0]: c[2] for c in s.checks}
    assert verdicts["Figures 10–11: 1000 r/min: paper period-1"] is True
    assert verdicts["Figures 10–11: 4000 r/min: paper chaotic"] is False
    assert verdicts["Figures 7–9: coupled has the wider chaotic region"] is None
    assert verdicts["Figures 16–17: r = 2: paper chaotic"] is False


def test_a_verdict_that_flips_with_the_tolerance_is_borderline():
    speeds = [1000.0, 4000.0, 8000.0]
    point = {"input_torque": 10.0, "mesh_damping_ratio": 0.05, "rayleigh_damping_ratio": 0.02}
    done = _prescreen_done(point, ["period-1"] * 3, ["period-1"] * 3, ["period-1"] * 3, speeds)
    i = cal.Task("prescreen", tuple(sorted(point.items())), "fig09_coupled").id
    fine = json.loads(json.dumps(done[i]["results"][f"{cal.FINE_REL_TOL:g}"]))
    fine["steps"][0]["motion"] = "quasi-periodic"  # 1000 r/min reads aperiodic at the tighter tolerance
    done[i]["results"][f"{cal.FINE_REL_TOL:g}"] = fine
    s = cal.score("prescreen", point, done)
    assert s.borderline == ["Figures 10–11: 1000 r/min: paper period-1"]


def test_grids_and_ranges():
    grid = cal.coarse_grid()
    assert len(grid) >= 100
    torques = sorted({p["input_torque"] for p in grid})
    assert torques[0] == 1.0 and torques[-1] == 200.0
    assert np.allclose(np.diff(np.log(torques)), np.log(200.0) / (len(torques) - 1), rtol=1e-3)  # log-spaced
    assert {p["mesh_damping_ratio"] for p in grid} >= {0.01, 0.1}
    assert {p["rayleigh_damping_ratio"] for p in grid} >= {0.005, 0.05}
    local = cal.refine_around(grid[0], grid)
    assert all(0.1 <= p["input_torque"] <= 200.0 and 0.01 <= p["mesh_damping_ratio"] <= 0.1 for p in local)
    # around the coarse grid's lowest torque the refinement steps below it (half a coarse step, in log), inside
    # the accepted range
    lowest = min(grid, key=lambda p: (p["input_torque"], p["mesh_damping_ratio"], p["rayleigh_damping_ratio"]))
    below = sorted({p["input_torque"] for p in cal.refine_around(lowest, grid)})
    assert below[0] == pytest.approx(1.0 / math.sqrt(torques[1] / torques[0]), rel=1e-3) and below[1] == 1.0
    # a narrower span inside the accepted range, below the default one
    assert sorted({p["input_torque"] for p in cal.coarse_grid(3, 1, 1, {"input_torque": (0.25, 1.0)})}) == \
        [0.25, 0.5, 1.0]


@pytest.mark.parametrize("ranges, fragment", [({"input_torque": (0.05, 10.0)}, r"accepted: within \[0\.1, 200\]"),
                                              ({"mesh_damping_ratio": (0.0, 0.5)}, r"within \[0\.01, 0\.1\]"),
                                              ({"rayleigh_damping_ratio": (0.01, 0.2)}, r"within \[0\.005, 0\.05\]")])
def test_bad_ranges_are_refused_naming_the_accepted_range(ranges, fragment):
    with pytest.raises(ConfigError, match=fragment):
        cal.coarse_grid(ranges=ranges)


@pytest.mark.parametrize("preset, torque, xi, rayleigh", [("paper_100Nm.yaml", 100.0, 0.07, 0.02),
                                                         ("paper_10Nm.yaml", 10.15, 0.055, 0.008891)])
def test_the_presets_load(preset, torque, xi, rayleigh):
    calibrated = load_config(CONFIGS / "paper.yaml")
    former = load_config(CONFIGS / preset)
    assert former["load"]["input_torque"] == torque
    assert former["mesh"]["damping_ratio"] == xi and former["shafts"]["rayleigh_damping_ratio"] == rayleigh
    assert calibrated["load"]["input_torque"] != former["load"]["input_torque"]
    # apart from the calibrated choices the files hold the same model (and the presets keep the 12.5 us step and
    # the 20 kHz cutoff their regimes were measured at)
    from gearbox_sim_node.model.config import flatten

    a, b = flatten(calibrated), flatten(former)
    differ = {k for k in a if a[k] != b[k]}
    assert differ <= {"load.input_torque", "mesh.damping_ratio", "shafts.rayleigh_damping_ratio", "mesh.te_phase",
                      "solver.substeps", "solver.modal_cutoff_hz"}


def test_the_default_is_a_best_scoring_point_of_the_calibration_report():
    """msg_configs/paper.yaml holds a point of docs/paper_calibration.md's full studies with the top score (its table
    rounds to 4 digits; among points of equal score the default stays where it is), and the report says so."""
    report = (CONFIGS.parent / "docs" / "paper_calibration.md").read_text()
    rows = re.findall(r"^\| (\d+) \| ([0-9.e+-]+) \| ([0-9.e+-]+) \| ([0-9.e+-]+) \| ([0-9.e+-]+) \| (\d+) ",
                      report, re.M)
    assert rows and rows[0][0] == "1", "no rank-1 row in docs/paper_calibration.md"
    cfg = load_config(CONFIGS / "paper.yaml")
    shipped = (cfg["load"]["input_torque"], cfg["mesh"]["damping_ratio"], cfg["shafts"]["rayleigh_damping_ratio"],
               math.degrees(cfg["mesh"]["te_phase"]))
    mine = [r for r in rows if all(math.isclose(float(v), w, rel_tol=1e-3, abs_tol=1e-9)
                                   for v, w in zip(r[1:5], shipped))]
    assert mine, "the default is not among the report's fully studied points"
    assert int(mine[0][5]) == int(rows[0][5])
    assert f"is rank {mine[0][0]} with {mine[0][5]} claims, the top score;" in report
    # and the comment quotes the score the report gives it
    assert f"{mine[0][5]} of the paper's 24 claims" in (CONFIGS / "paper.yaml").read_text()


TINY = cal.Settings(settle_periods=20, record_periods=12, prescreen_speeds=6, quick=True)


@pytest.mark.slow
def test_a_resumed_calibration_equals_an_uninterrupted_one(tmp_path, monkeypatch):
    grid = cal.coarse_grid(2, 1, 1)
    kw = dict(grid=grid, refine_best=1, phase_best=1, full_best=1, workers=1, settings=TINY)
    whole = cal.calibrate(tmp_path / "whole.jsonl", **kw)
    assert whole.complete

    stop = StopFlag()
    real_add = cal.TaskFile.add
    added = []

    def add_then_stop(self, row):
        real_add(self, row)
        added.append(row["id"])
        if len(added) == 4:  # as Ctrl-C would, in the middle of the pre-screen
            stop.set()

    monkeypatch.setattr(cal.TaskFile, "add", add_then_stop)
    first = cal.calibrate(tmp_path / "cut.jsonl", stop=stop, **kw)
    assert not first.complete and len(cal.TaskFile(tmp_path / "cut.jsonl").done) == 4
    monkeypatch.setattr(cal.TaskFile, "add", real_add)
    resumed = cal.calibrate(tmp_path / "cut.jsonl", **kw)
    assert resumed.complete
    assert [(s.point, s.score, s.checks, s.borderline) for s in resumed.full] == \
        [(s.point, s.score, s.checks, s.borderline) for s in whole.full]
    assert [(s.point, s.score) for s in resumed.prescreened] == [(s.point, s.score) for s in whole.prescreened]
    strip = lambda d: {k: {x: y for x, y in v.items() if x != "wall_s"} for k, v in d.items()}  # noqa: E731
    assert strip(cal.TaskFile(tmp_path / "cut.jsonl").done) == strip(cal.TaskFile(tmp_path / "whole.jsonl").done)

    report = cal.write_report(resumed, tmp_path / "paper_calibration.md", tmp_path / "fig", 1, "local process",
                              TINY)
    assert resumed.step_check is not None and resumed.step_check[1] > 0
    text = report.read_text()
    assert "## Best points (full studies)" in text and (tmp_path / "fig" / "heatmap_prescreen.png").exists()


def test_the_four_studies_of_the_base_model_at_4000_rpm_are_one_simulation():
    """Figure 11 at 4000 r/min, Figure 13 at b0 = 6 um, Figure 15 at s = 1 and Figure 17 at r = 1 all run the
    unmodified model at 4000 r/min: the paper's chaos in one and period-1 in the others cannot all agree."""
    assert sorted(cal.same_simulation_claims()) == sorted(["fig11_4000rpm", "fig13_b6um", "fig15_s1", "fig17_r1"])


def test_claims_evaluated_by_paper_and_by_calibrate_are_the_same_rules():
    """``paper.evaluate`` (from Poincare points) and the calibration's scoring (from the task rows it keeps)
    give the same verdicts for the same studies."""
    st = cal.Settings(settle_periods=20, record_periods=12, prescreen_speeds=6, quick=True)
    point = {"input_torque": 10.0, "mesh_damping_ratio": 0.07, "rayleigh_damping_ratio": 0.02}
    done = {}
    sweeps, points = paper.studies(quick=True)
    # a stand-in for the simulations: every study's steps from one tiny synthetic orbit per step
    rng = np.random.default_rng(1)
    from gearbox_sim_node.analysis.sweep_analysis import StepPoints

    for s in sweeps + [p for g in points.values() for p in g]:
        s.steps = []
        for i, v in enumerate(s.values):
            period = 1 + (i % 3)
            base = rng.normal(size=(period, 2))
            pts = np.array([base[k % period] for k in range(60)])
            s.steps.append(StepPoints(i, v, s.speed_rpm if s.parameter != "speed_rpm" else v, pts, np.ones(2)))
        res = {f"{t:g}": cal._slim(paper.classified([s], t)[s.key]) for t in cal.TOLERANCES}
        task = cal.Task("full", tuple(sorted(point.items())), s.key, st)
        done[task.id] = {"id": task.id, "results": res, "dte_peak": paper.dte_peak(s)}
    direct = cal.checks_of(paper.evaluate(sweeps, points))
    scored = cal.score("full", point, done, st)
    assert [c[2] for c in direct] == [c[2] for c in scored.checks]
    assert [c[1] for c in direct] == [c[1] for c in scored.checks]


@pytest.mark.parametrize("torque", [10.0, 100.0])
def test_static_margins_follow_the_statics_of_the_load(torque):
    """What decides the regime: the static mesh deflection is F / k_mean with F = T / (rb1 cos beta_b), and the
    largest static bearing translation beyond its clearance is the axial one, each of the shaft's two bearings
    taking half the mesh force's axial component F sin(beta_b) on its axial stiffness (simple statics of the
    helical mesh force, independent of the FE solve)."""
    from gearbox_sim_node.model.assembly import GearboxModel

    cfg = load_config(None, [f"load.input_torque={torque}"])
    model = GearboxModel(cfg)
    m = model.static_margins()
    g = GearPairGeometry.from_config(cfg["gears"])
    force = torque / (g.base_radii[0] * np.cos(g.base_helix_angle))
    assert m["static_mesh_deflection_m"] == pytest.approx(force / cfg["mesh"]["stiffness_mean"], rel=1e-12)
    axial = force * np.sin(g.base_helix_angle) / (2 * cfg["bearings"]["axial_stiffness"])
    assert m["static_bearing_deflection_beyond_clearance_m"] == pytest.approx(axial, rel=2e-3)
    tooth_only = GearboxModel(load_config(None, [f"load.input_torque={torque}", "model.case=tooth_only"]))
    assert tooth_only.static_margins()["static_bearing_deflection_beyond_clearance_m"] is None


@pytest.mark.slow
def test_a_local_dask_cluster_scores_the_same_as_local_processes(tmp_path):
    distributed = pytest.importorskip("distributed")
    grid = cal.coarse_grid(2, 1, 1)
    kw = dict(grid=grid, refine_best=0, phase_best=0, full_best=0, settings=TINY, check_others=False)
    local = cal.calibrate(tmp_path / "local.jsonl", workers=2, **kw)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       host="127.0.0.1")
    try:
        remote = cal.calibrate(tmp_path / "dask.jsonl", dask_scheduler=cluster.scheduler_address, **kw)
    finally:
        cluster.close()
    assert local.complete and remote.complete
    assert [(s.point, s.checks) for s in local.prescreened] == [(s.point, s.checks) for s in remote.prescreened]


def test_tasks_of_another_base_model_are_not_taken_as_done(tmp_path):
    """A task file kept across a change of the base model (another config value, not one of the calibrated
    choices) must not hand back the old results."""
    shipped = cal.base_digest()
    other = cal.base_digest(None, ["mesh.half_backlash=5e-6"])
    assert shipped != other
    assert cal.base_digest(None, ["load.input_torque=50"]) == shipped  # a calibrated choice: set per point anyway
    store = cal.TaskFile(tmp_path / "t.jsonl", shipped)
    store.add({"id": "x", "results": {}, "dte_peak": 0.0})
    assert "x" in cal.TaskFile(tmp_path / "t.jsonl", shipped).done
    assert "x" not in cal.TaskFile(tmp_path / "t.jsonl", other).done


def test_step_classification_counts_the_steps_classified_alike(monkeypatch):
    # a stand-in for the sweeps: each step's motion is a function of the speed, the substeps and the stretch, so
    # the counts are known: at 4 n substeps the two highest speeds differ, on the later stretch the highest one
    speeds = [1000.0, 2000.0, 3000.0, 4000.0]
    calls = []

    def fake_run_task(task, config_path=None, base_overrides=(), stop=None):
        n = int(base_overrides[-1].split("=")[1])
        later = task.settings.settle_periods > cal.SETTLE_PERIODS
        calls.append((task.study, n, later))
        steps = [{"speed_rpm": v, "motion": "chaotic" if (n >= 20 and v >= 3000.0) or (later and v == 4000.0)
                  else "period-1"} for v in speeds]
        return {"results": {f"{cal.SWEEP_REL_TOL:g}": {"steps": steps}}}

    monkeypatch.setattr(cal, "run_task", fake_run_task)
    rows = cal.step_classification([5], base_overrides=["load.input_torque=10"])
    assert rows == [{"substeps": 5, "finer_substeps": 20, "alike_finer": 3 * 2, "compared_finer": 3 * 4,
                     "alike_later": 3 * 3, "compared_later": 3 * 4}]
    # each sweep once per (substeps, stretch): the n-substep runs are shared by both comparisons
    assert sorted(calls) == sorted((k, n, later) for k in paper.SPEED_SWEEPS
                                   for n, later in ((5, False), (20, False), (5, True)))


def test_the_shipped_calibration_tasks_stay_valid_for_the_shipped_default():
    """Every task of docs/paper_calibration/tasks.jsonl is taken as done for the shipped base model: the pre-screen
    runs at its own step (PRESCREEN_SUBSTEPS), so a change of the node's default step does not void the search
    (`gearbox-sim calibrate --tasks` would start over)."""
    path = CONFIGS.parent / "docs" / "paper_calibration" / "tasks.jsonl"
    rows = sum(1 for line in path.open() if line.strip())
    assert len(cal.TaskFile(path, cal.base_digest(None, cal.prescreen_overrides())).done) == rows
