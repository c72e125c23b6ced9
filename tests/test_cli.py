"""Tests of the ``gearbox-sim`` command line (gearbox_sim_node.cli), run in-process through ``main(argv)``.

``bench`` is not exercised (it is slow). One subprocess test checks the installed console script.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gearbox_sim_node import __version__
from gearbox_sim_node import signals as sg
from gearbox_sim_node.cli import main

DESCRIBE_KEYS = ("pitch_radius_m", "base_radius_m", "centre_distance_m", "contact_ratio_profile",
                 "contact_ratio_face", "pinion", "wheel", "mesh_stiffness_iso6336_N_per_m", "dof_count",
                 "modal_cutoff_hz", "retained_modes", "step_s")


def run_cli(capsys, *argv):
    """(exit code, stdout, stderr) of ``gearbox-sim argv...``."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def expect_error(capsys, *argv, fragments=()):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2, (code, out, err)
    assert err.startswith("gearbox-sim: error: "), err
    for frag in fragments:
        assert frag in err, f"{frag!r} not in {err!r}"
    return err


# ----------------------------------------------------------------------------------------- describe
@pytest.fixture(scope="module")
def described():
    """``describe --json`` (module-scoped: it builds the model and the modal basis)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["describe", "--json"])
    assert code == 0
    return json.loads(buf.getvalue())


def test_describe_json(described):
    d = described
    for key in DESCRIBE_KEYS:
        assert key in d, key
    assert d["version"] == __version__
    assert d["case"] == "coupled" and d["fidelity"] == "fe"
    rp, rb = d["pitch_radius_m"], d["base_radius_m"]
    assert len(rp) == 2 and len(rb) == 2
    assert all(0 < b < p for b, p in zip(rb, rp))
    assert d["centre_distance_m"] == pytest.approx(0.15943, abs=1e-5)
    assert d["centre_distance_m"] == pytest.approx(sum(rp), rel=1e-12)  # no profile shift
    assert d["contact_ratio_profile"] == pytest.approx(1.42, abs=0.01)
    assert d["contact_ratio_face"] == pytest.approx(0.75, abs=0.01)
    # gear bodies: solid steel disks of pitch radius and face width 35 mm
    for name, r in (("pinion", rp[0]), ("wheel", rp[1])):
        mass = d[name]["mass_kg"]
        assert mass == pytest.approx(7850.0 * math.pi * r * r * 0.035, rel=1e-9)
        assert d[name]["polar_inertia_kg_m2"] == pytest.approx(0.5 * mass * r * r, rel=1e-9)
    assert d["wheel"]["mass_kg"] > d["pinion"]["mass_kg"] > 0
    assert d["mesh_stiffness_iso6336_N_per_m"] == pytest.approx(6e8, rel=0.15)
    assert d["mesh_stiffness_configured_N_per_m"] == 6e8
    assert d["dof_count"] == 252
    assert d["modal_cutoff_hz"] == 15000.0
    assert isinstance(d["retained_modes"], int) and 0 < d["retained_modes"] < d["dof_count"]
    assert d["highest_retained_mode_hz"] <= d["modal_cutoff_hz"] < d["first_dropped_mode_hz"]
    from gearbox_sim_node.model.config import load_config

    solver = load_config()["solver"]
    assert d["step_s"] == pytest.approx(1.0 / (solver["sample_rate_hz"] * solver["substeps"]), rel=1e-12)
    assert d["mesh_frequency_hz"] == pytest.approx(23 * 4000 / 60, rel=1e-12)


def test_describe_text_prints_the_same_keys(capsys, described):
    code, out, err = run_cli(capsys, "describe")
    assert code == 0 and err == ""
    lines = out.splitlines()
    top = {ln.split(":", 1)[0] for ln in lines if ln and not ln.startswith(" ")}
    assert top == set(described)
    values = dict(ln.split(": ", 1) for ln in lines if ": " in ln and not ln.startswith(" "))
    assert float(values["centre_distance_m"]) == pytest.approx(described["centre_distance_m"], rel=1e-5)
    assert int(values["dof_count"]) == 252
    assert int(values["retained_modes"]) == described["retained_modes"]
    assert [float(x) for x in values["pitch_radius_m"].split(",")] == pytest.approx(described["pitch_radius_m"],
                                                                                   rel=1e-5)
    nested = {ln.strip().split(":", 1)[0] for ln in lines if ln.startswith("  ")}
    assert {"mass_kg", "polar_inertia_kg_m2", "diametral_inertia_kg_m2"} <= nested


def test_describe_follows_overrides(capsys):
    code, out, _ = run_cli(capsys, "describe", "--json", "--set", "model.fidelity=lumped",
                           "--set", "load.speed_rpm=3000")
    assert code == 0
    d = json.loads(out)
    assert d["fidelity"] == "lumped" and d["speed_rpm"] == 3000.0
    assert d["mesh_frequency_hz"] == pytest.approx(23 * 3000 / 60, rel=1e-12)
    assert "retained_modes" not in d  # FE-only entries


# -------------------------------------------------------------------------------------------- modes
def test_modes_json(capsys):
    code, out, err = run_cli(capsys, "modes", "--json", "--count", "5")
    assert code == 0 and err == ""
    rows = json.loads(out)
    assert isinstance(rows, list) and len(rows) == 5
    f = [r["frequency_hz"] for r in rows]
    assert all(x > 0 for x in f)
    assert f == sorted(f)
    assert [r["index"] for r in rows] == [1, 2, 3, 4, 5]
    for r in rows:
        assert isinstance(r["description"], str) and r["description"].strip()
    # text output: one line per mode, same frequencies
    code, out, _ = run_cli(capsys, "modes", "--count", "3")
    assert code == 0
    lines = out.strip().splitlines()
    assert len(lines) == 3
    assert float(lines[0].split()[1]) == pytest.approx(f[0], abs=0.01)


@pytest.mark.parametrize("count", ["0", "-3"])
def test_modes_count_must_be_positive(capsys, count):
    expect_error(capsys, "modes", "--count", count, fragments=("--count", "accepted: >= 1"))


# ---------------------------------------------------------------------------------- config errors
@pytest.mark.parametrize("command", ["describe", "modes", "run"])
def test_out_of_range_override_exits_2(capsys, command):
    expect_error(capsys, command, "--set", "mesh.half_backlash=-1",
                 fragments=("mesh.half_backlash", "accepted: float in [0, 0.001]"))


@pytest.mark.parametrize("override, fragments", [
    ("mesh.no_such_key=1", ("unknown key 'mesh.no_such_key'", "half_backlash")),
    ("nosection.key=1", ("unknown section 'nosection'",)),
    ("mesh.half_backlash", ("expected section.key=value",)),
    ("model.case=loose", ("model.case", "accepted: one of tooth_only, uncoupled, coupled")),
])
def test_bad_override_exits_2(capsys, override, fragments):
    expect_error(capsys, "describe", "--set", override, fragments=fragments)


def test_missing_config_file_exits_2(capsys, tmp_path):
    expect_error(capsys, "describe", "--config", str(tmp_path / "nope.yaml"), fragments=("config file not found",))


# ----------------------------------------------------------------------------------------- calibrate
@pytest.mark.parametrize("flag, value", [("--refine-best", "-1"), ("--phase-best", "51"), ("--full-best", "99")])
def test_calibrate_stage_sizes_out_of_range_are_refused_before_anything_runs(capsys, tmp_path, flag, value):
    tasks = tmp_path / "tasks.jsonl"
    expect_error(capsys, "calibrate", flag, value, "--tasks", str(tasks), "--report", str(tmp_path / "r.md"),
                 fragments=(flag, f"got {value}", "accepted: 0 to 50"))
    assert not tasks.exists() and not (tmp_path / "r.md").exists()


# ---------------------------------------------------------------------------------------------- run
@pytest.mark.parametrize("name, fragment", [("x.npz", "exists; accepted: a new file"),
                                            ("x.txt", "accepted: a new F.mcap (a recording) or F.npz (arrays)"),
                                            ("folder", "accepted: a new F.mcap (a recording) or F.npz (arrays)")])
def test_run_out_npz_that_exists_or_another_suffix_is_refused_and_nothing_written(capsys, tmp_path, name, fragment):
    """Before: an existing F.npz was overwritten, and F.txt or a folder F made F.txt.npz / F.npz while the summary
    said F."""
    (tmp_path / "x.npz").write_bytes(b"keep")
    (tmp_path / "folder").mkdir()
    before = sorted(tmp_path.iterdir())
    expect_error(capsys, "run", "--mesh-periods", "5", "--out", str(tmp_path / name), fragments=(fragment,))
    assert sorted(tmp_path.iterdir()) == before and (tmp_path / "x.npz").read_bytes() == b"keep"


def test_run_out_npz_through_a_file_is_one_line_naming_it(capsys, tmp_path):
    (tmp_path / "file").write_text("x")
    code, _, err = run_cli(capsys, "run", "--mesh-periods", "5", "--out", str(tmp_path / "file" / "x.npz"))
    assert code == 1 and "a part of that path is a file" in err and err.count("\n") == 1


def test_run_json_and_npz(capsys, tmp_path):
    out_path = tmp_path / "sub" / "x.npz"
    code, out, err = run_cli(capsys, "run", "--speed-rpm", "3000", "--settle-periods", "10", "--mesh-periods", "20",
                             "--json", "--out", str(out_path))
    assert code == 0, err
    s = json.loads(out)
    assert s["speed_rpm"] == 3000.0 and s["case"] == "coupled" and s["fidelity"] == "fe"
    assert s["real_time_factor"] > 0 and s["wall_s"] > 0
    # run_for rounds each stretch to whole samples: 10 periods -> 174 samples, 20 -> 348 (f_mesh = 1150 Hz)
    fs, fm = 20000.0, 23 * 3000 / 60
    n_settle, n_rec = round(10 / fm * fs), round(20 / fm * fs)
    assert s["simulated_s"] == pytest.approx((n_settle + n_rec) / fs, rel=1e-12)
    # Poincare points: crossings inside the recorded stretch; 20 here, mesh_periods +- 1 in general
    assert s["poincare_points"] == 20
    assert 0.0 <= s["tooth_separation_fraction"] <= 1.0
    assert s["out"] == str(out_path)
    with np.load(out_path) as z:
        assert set(z.files) >= {"time", "data", "channels", "units", "strobe_time", "strobe_data"}
        assert z["data"].shape == (n_rec, sg.N_CHANNELS)
        assert z["time"].shape == (n_rec,)
        assert tuple(z["channels"].tolist()) == sg.CHANNEL_NAMES
        assert tuple(z["units"].tolist()) == tuple(c.unit for c in sg.CHANNELS)
        np.testing.assert_allclose(np.diff(z["time"]), 1 / fs, rtol=1e-9)
        assert z["time"][0] == pytest.approx(n_settle / fs, rel=1e-12)
        assert z["strobe_time"].shape == (20,)
        assert z["strobe_data"].shape == (20, sg.N_CHANNELS)
        assert np.all(np.isfinite(z["data"])) and np.all(np.isfinite(z["strobe_data"]))
        # strobes at whole mesh periods inside the recorded stretch
        k = z["strobe_time"] * fm
        np.testing.assert_allclose(k, np.round(k), atol=1e-6)
        assert z["time"][0] < z["strobe_time"][0] and z["strobe_time"][-1] <= z["time"][-1] + 1 / fs
        dte = z["data"][:, sg.CHANNEL_INDEX["dte"]]
        assert s["dte_mean_m"] == pytest.approx(float(dte.mean()), rel=1e-12)
        assert s["dte_peak_to_peak_m"] == pytest.approx(float(np.ptp(dte)), rel=1e-12)


def test_run_text_lumped(capsys):
    code, out, err = run_cli(capsys, "run", "--set", "model.fidelity=lumped", "--speed-rpm", "500",
                             "--settle-periods", "5", "--mesh-periods", "10")
    assert code == 0, err
    values = dict(ln.split(": ", 1) for ln in out.splitlines() if ": " in ln)
    assert values["fidelity"] == "lumped"
    assert float(values["real_time_factor"]) > 0
    assert abs(int(values["poincare_points"]) - 10) <= 1


@pytest.mark.parametrize("argv, fragments", [
    (("--speed-rpm", "1e9"), ("speed_rpm", "accepted: [0, 10000] r/min")),
    (("--speed-rpm", "-5"), ("speed_rpm", "accepted: [0, 10000] r/min")),
    (("--speed-rpm", "nan"), ("speed_rpm", "accepted: [0, 10000] r/min")),
    (("--mesh-periods", "0"), ("--mesh-periods", "accepted: a finite number in [1, ")),
    (("--mesh-periods", "inf"), ("--mesh-periods", "accepted: a finite number in [1, ")),
    (("--settle-periods", "-1"), ("--settle-periods", "accepted: a finite number in [0, ")),
])
def test_run_rejects_bad_arguments(capsys, tmp_path, argv, fragments):
    out_path = tmp_path / "never.npz"
    expect_error(capsys, "run", *argv, "--out", str(out_path), fragments=fragments)
    assert not out_path.exists()


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "--speed-rpm", "fast"])
    assert info.value.code == 2
    assert "invalid float value" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main([])
    assert info.value.code == 2


# ----------------------------------------------------------------------------------- console script
@pytest.mark.slow
def test_console_script_version():
    exe = shutil.which("gearbox-sim") or str(Path(sys.executable).parent / "gearbox-sim")
    assert Path(exe).exists(), "console script gearbox-sim is not installed"
    r = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == __version__


@pytest.mark.slow
def test_bench_json_rows_have_the_documented_fields(capsys):
    """`bench --json` prints one row per speed with the documented keys (figures are not asserted: speed is
    measured by the benchmark, not by tests)."""
    assert main(["bench", "--quick", "--json", "--speeds-rpm", "4000"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 1
    row = rows[0]
    for key in ("case", "speed_rpm", "real_time_factor", "speedup_vs_scipy", "kernel_poincare_error_m",
                "scipy_rtol", "scipy_accuracy_matched", "cores"):
        assert key in row, key
    assert row["case"] == "coupled" and row["speed_rpm"] == 4000.0
    assert row["real_time_factor"] > 0 and row["speedup_vs_scipy"] > 0
    assert isinstance(row["scipy_accuracy_matched"], bool)


@pytest.mark.slow
def test_bench_faults_runs_every_modelled_fault_beside_the_healthy_kernel(capsys):
    """`bench --faults --json`: every fault key is active in the faulty kernel and the ratio is the rounds'
    faulty / healthy real-time factor (figures are not asserted)."""
    from gearbox_sim_node.solver.programs import FAULT_KEYS

    assert main(["bench", "--faults", "--quick", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert sorted(r["faults"]) == sorted(FAULT_KEYS)
    assert all(r["faults"][k] > 0 for k in FAULT_KEYS if not k.endswith("_tooth"))
    assert r["speed_rpm"] == 8000.0 and r["goal"] == 0.85 and len(r["rounds"]) == 3
    for row in r["rounds"]:
        assert row["healthy_rtf"] > 0 and row["ratio"] == pytest.approx(row["faulty_rtf"] / row["healthy_rtf"])
    assert r["median_ratio"] == sorted(row["ratio"] for row in r["rounds"])[1]
    assert r["median_cpu_ratio"] == sorted(row["cpu_ratio"] for row in r["rounds"])[1] > 0


@pytest.mark.parametrize("speeds", ["abc", "", "0", "-5,1000", "nan"])
def test_bench_refuses_bad_speed_lists(capsys, speeds):
    assert main(["bench", "--quick", f"--speeds-rpm={speeds}"]) == 2
    err = capsys.readouterr().err
    assert "--speeds-rpm" in err and "accepted" in err


@pytest.mark.parametrize("args, fragment", [
    (["listen", "--duration", "-1"], "--duration: got -1.0; accepted: > 0 s"),
    (["command", "speed", "100", "--timeout", "0"], "--timeout: got 0.0; accepted: > 0 s"),
    (["sweep", "--start", "1000", "--stop", "2000", "--step", "500", "--workers", "0", "--out", "x.mcap"],
     "--workers: got 0; accepted: > 0 processes"),
    (["paper", "--workers", "-2"], "--workers: got -2; accepted: > 0 processes"),
    (["replay", "no_such_file.mcap", "--rate", "-1"], "--rate: got -1.0"),
    (["replay", "no_such_file.mcap", "--wait-subscribers", "-1"], "--wait-subscribers: got -1; accepted: an int >= 0"),
])
def test_bad_options_of_the_ros_and_sweep_commands_are_refused(args, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    assert fragment in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written


def test_run_out_mcap_summarises_the_run_it_wrote(capsys, tmp_path):
    """``run --out F.mcap`` simulates the point once: the printed summary describes the samples in the file."""
    from gearbox_sim_node.analysis.recording import read_recording, read_signals

    out_path = tmp_path / "point.mcap"
    code, out, err = run_cli(capsys, "run", "--set", "model.fidelity=lumped", "--speed-rpm", "3000",
                             "--settle-periods", "30", "--mesh-periods", "20", "--json", "--out", str(out_path))
    assert code == 0, err
    s = json.loads(out)
    rec = read_recording(out_path)
    (step,) = rec.sweep_steps()
    _, values = read_signals(rec, ["dte", "contact_state"])
    assert s["poincare_points"] == len(step.strobe_time) == 20
    assert s["dte_mean_m"] == float(values[:, 0].mean())
    assert s["dte_peak_to_peak_m"] == float(np.ptp(values[:, 0]))
    assert s["tooth_separation_fraction"] == float(np.mean(values[:, 1] == 0))
    assert s["simulated_s"] == pytest.approx(step.record_end_s, rel=1e-12)
    assert s["out"] == str(out_path)
    expect_error(capsys, "run", "--out", str(out_path), fragments=("exists; accepted: a new file",))


@pytest.mark.parametrize("argv, fragment", [(["--calibration", "0"], "--calibration: got 0; accepted: 1 to 108"),
                                            (["--calibration", "109"], "--calibration: got 109"),
                                            (["--calibration", "2", "--workers", "0"], "--workers: got 0; accepted")])
def test_bench_calibration_refuses_bad_point_counts(capsys, argv, fragment):
    assert main(["bench", *argv]) == 2
    assert fragment in capsys.readouterr().err


@pytest.mark.slow
def test_bench_calibration_times_the_speed_sweeps_of_its_points(capsys):
    """`bench --calibration 1 --json`: the three speed sweeps of one grid point through the calibration's task
    runner, and the rates derived from the measured wall time (figures are not asserted)."""
    assert main(["bench", "--calibration", "1", "--workers", "1", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert (r["points"], r["tasks"], r["workers"]) == (1, 3, 1)
    assert r["wall_s"] > 0 and r["task_seconds_per_point"] > 0
    assert r["points_per_minute"] == pytest.approx(60.0 / r["wall_s"])
    assert r["minutes_per_100_points"] == pytest.approx(100.0 * r["wall_s"] / 60.0)


@pytest.mark.parametrize("substeps", ["", "x", "0", "300", "5,-1"])
def test_bench_classification_refuses_bad_substeps(capsys, substeps):
    assert main(["bench", f"--classification={substeps}"]) == 2
    err = capsys.readouterr().err
    assert "--classification" in err and "accepted" in err and "4 n <= 1000" in err
