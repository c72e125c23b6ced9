"""Tests of the model configuration: schema, YAML loader, validation, overrides (gearbox_sim_node.model.config)."""

import copy
import math
import re

import pytest
import yaml

from gearbox_sim_node.model import config as C
from gearbox_sim_node.model.config import (
    DEFAULT_CONFIG_PATH,
    SCHEMA,
    ConfigError,
    Param,
    apply_overrides,
    flatten,
    load_config,
    parse_override,
    read_yaml,
    validate,
)


def paper_raw():
    """The unvalidated paper configuration, a fresh copy each call."""
    return read_yaml(DEFAULT_CONFIG_PATH)


def accepted(dotted):
    section, key = dotted.split(".")
    return SCHEMA[section][key].accepted()


def raises_config_error(fn, *fragments):
    """Call ``fn``, expect a ConfigError, and check that every fragment appears in its message."""
    with pytest.raises(ConfigError) as info:
        fn()
    msg = str(info.value)
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in error message {msg!r}"
    return msg


# ----------------------------------------------------------------------------- 1. default config, paper values

PAPER_VALUES = {
    "gears.pinion_teeth": 23,
    "gears.wheel_teeth": 57,
    "gears.normal_module": 3.85e-3,
    "gears.normal_pressure_angle_deg": 25.0,
    "gears.helix_angle_deg": 15.0,
    "gears.face_width": 0.035,
    "mesh.stiffness_mean": 6e8,
    "mesh.stiffness_amplitude": 6e7,
    "mesh.te_amplitude": 14.1e-6,
    "mesh.half_backlash": 12e-6 / 2,
    "shafts.poisson_ratio": 0.3,
    "shafts.elements": 20,
    "shafts.young_modulus": 2.09e11,
    "bearings.radial_stiffness": 5e7,
    "bearings.axial_stiffness": 1e7,
    "bearings.tilt_stiffness": 5e5,
    "bearings.damping": 1000.0,
    "bearings.radial_clearance": 6e-6,
    "bearings.axial_clearance": 6e-6,
}


def test_default_config_file_exists_and_is_the_default():
    assert DEFAULT_CONFIG_PATH.is_file(), DEFAULT_CONFIG_PATH
    assert load_config() == load_config(DEFAULT_CONFIG_PATH) == load_config(str(DEFAULT_CONFIG_PATH))


@pytest.mark.parametrize("dotted, expected", PAPER_VALUES.items(), ids=list(PAPER_VALUES))
def test_paper_values_in_si(dotted, expected):
    flat = flatten(load_config())
    value = flat[dotted]
    section, key = dotted.split(".")
    assert type(value) is (int if SCHEMA[section][key].kind == "int" else float), (dotted, value)
    assert value == pytest.approx(expected, rel=1e-12, abs=0.0), dotted


def test_paper_choices_and_derived_defaults():
    cfg = load_config()
    assert cfg["model"]["case"] == "coupled"
    assert cfg["model"]["fidelity"] == "fe"
    assert cfg["gears"]["drive_direction"] == 1
    for key in ("pinion_mass", "pinion_polar_inertia", "pinion_diametral_inertia",
                "wheel_mass", "wheel_polar_inertia", "wheel_diametral_inertia"):
        assert cfg["gears"][key] is None, key


def test_every_schema_key_present_in_schema_order():
    cfg = load_config()
    assert list(cfg) == list(SCHEMA)
    for section, params in SCHEMA.items():
        assert list(cfg[section]) == list(params), section
    # paper.yaml itself declares exactly the schema's keys (nothing extra that validate would reject)
    raw = paper_raw()
    assert set(raw) == set(SCHEMA)
    for section, params in SCHEMA.items():
        assert set(raw[section]) == set(params), section


def test_flatten_one_entry_per_parameter_in_schema_order():
    cfg = load_config()
    flat = flatten(cfg)
    expected_keys = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]]
    assert list(flat) == expected_keys
    assert len(flat) == sum(len(p) for p in SCHEMA.values())
    for dotted, value in flat.items():
        s, k = dotted.split(".")
        assert value is cfg[s][k] or value == cfg[s][k]


# ----------------------------------------------------------------------------- 2. YAML loader

@pytest.mark.parametrize("text, expected", [
    ("6e8", 6e8), ("6.0e8", 6e8), ("1.0e-6", 1e-6), ("1.0e6", 1e6), ("-1e-6", -1e-6), ("+6E8", 6e8),
    ("1e+3", 1e3), (".5e3", 500.0), ("14.1e-6", 14.1e-6),
])
def test_yaml_exponent_floats_load_as_floats(text, expected):
    value = C.yaml_load(f"x: {text}")["x"]
    assert type(value) is float, (text, value)
    assert value == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("text, expected", [("20", 20), ("-3", -3), ("coupled", "coupled"), ("1e", "1e"),
                                            ("e5", "e5"), ("null", None), ("true", True)])
def test_yaml_loader_leaves_other_scalars_alone(text, expected):
    value = C.yaml_load(f"x: {text}")["x"]
    assert value == expected and type(value) is type(expected), (text, value)


def test_custom_resolver_does_not_leak_into_safe_loader():
    # the resolver is added to a private SafeLoader subclass, not to yaml.SafeLoader itself
    assert yaml.safe_load("x: 6e8")["x"] == "6e8"


def test_exponent_floats_in_a_file_load_and_validate(tmp_path):
    text = DEFAULT_CONFIG_PATH.read_text()
    text = text.replace("stiffness_mean: 6.0e8", "stiffness_mean: 7e8")
    text = text.replace("radial_stiffness: 5.0e7", "radial_stiffness: 4E7")
    assert "stiffness_mean: 7e8" in text and "radial_stiffness: 4E7" in text
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    cfg = load_config(path)
    assert cfg["mesh"]["stiffness_mean"] == 7e8 and type(cfg["mesh"]["stiffness_mean"]) is float
    assert cfg["bearings"]["radial_stiffness"] == 4e7


@pytest.mark.parametrize("literal", [".nan", ".NaN", ".inf", "-.inf", "+.inf"])
def test_non_finite_rejected(literal):
    assert not math.isfinite(C.yaml_load(literal))
    raises_config_error(lambda: load_config(overrides=[f"mesh.stiffness_mean={literal}"]),
                        "mesh.stiffness_mean", "not a finite number", accepted("mesh.stiffness_mean"))


# ----------------------------------------------------------------------------- 3. bad configs

def _with(section, key, value):
    def make():
        raw = paper_raw()
        raw[section][key] = value
        return raw
    return make


def _without_key(section, key):
    def make():
        raw = paper_raw()
        del raw[section][key]
        return raw
    return make


# (id, raw factory, fragments the message must contain)
STRUCTURE_CASES = [
    ("unknown_key", _with("mesh", "stifness_mean", 1.0),
     ["mesh.stifness_mean", "unknown key", "accepted in 'mesh'", ", ".join(SCHEMA["mesh"])]),
    ("unknown_section", lambda: {**paper_raw(), "meshes": {"a": 1}},
     ["meshes", "unknown section", ", ".join(SCHEMA)]),
    ("missing_section", lambda: {k: v for k, v in paper_raw().items() if k != "bearings"},
     ["missing section", "bearings", ", ".join(SCHEMA["bearings"])]),
    ("section_not_mapping", lambda: {**paper_raw(), "solver": [1, 2]},
     ["missing section", "solver", ", ".join(SCHEMA["solver"])]),
    ("missing_key", _without_key("gears", "wheel_teeth"), ["gears.wheel_teeth", "missing key"]),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in STRUCTURE_CASES], ids=[c[0] for c in STRUCTURE_CASES])
def test_structure_errors(make, fragments):
    raises_config_error(lambda: validate(make()), *fragments)


def test_missing_key_message_names_accepted_range():
    raises_config_error(lambda: validate(_without_key("gears", "wheel_teeth")()),
                        "gears.wheel_teeth", accepted("gears.wheel_teeth"))


def test_validate_rejects_non_mapping():
    raises_config_error(lambda: validate([1, 2]), "must be a mapping", "list")


# (dotted, value, extra message fragment) -- each message must also contain the key and Param.accepted()
VALUE_CASES = [
    # wrong type
    ("mesh.stiffness_mean", "abc", "'abc' (str)"),
    ("mesh.half_backlash", "6e-6 m", "(str)"),
    ("gears.pinion_teeth", 2.5, "not a whole number"),
    ("shafts.elements", 20.5, "not a whole number"),
    ("mesh.stiffness_mean", True, "(bool)"),
    ("gears.pinion_teeth", True, "(bool)"),
    ("model.case", 1, "got 1"),
    ("mesh.half_backlash", None, "missing value"),
    ("mesh.stiffness_mean", [1.0], "(list)"),
    # out of range
    ("mesh.stiffness_mean", -1, "out of range"),
    ("mesh.stiffness_mean", 0, "out of range"),                    # open lower bound
    ("bearings.radial_stiffness", -5, "out of range"),
    ("bearings.axial_stiffness", 0.0, "out of range"),
    ("mesh.stiffness_mean", math.nan, "not a finite number"),
    ("mesh.stiffness_mean", math.inf, "not a finite number"),
    ("mesh.stiffness_mean", -math.inf, "not a finite number"),
    ("mesh.half_backlash", -1e-6, "out of range"),
    ("mesh.half_backlash", 2e-3, "out of range"),
    ("gears.pinion_teeth", 4, "out of range"),
    ("gears.pinion_teeth", 501, "out of range"),
    ("gears.wheel_teeth", 4, "out of range"),
    ("shafts.elements", 0, "out of range"),
    ("shafts.elements", -3, "out of range"),
    ("shafts.poisson_ratio", 0.5, "out of range"),                 # open upper bound
    ("shafts.poisson_ratio", -0.1, "out of range"),
    ("load.speed_rpm", 2e5, "out of range"),
    ("solver.sample_rate_hz", 999.0, "out of range"),
    ("gears.pinion_mass", 0.0, "out of range"),
    ("gears.pinion_mass", -1.0, "out of range"),
    # bad choice
    ("model.case", "foo", "'foo'"),
    ("model.case", "Coupled", "'Coupled'"),
    ("model.fidelity", "exact", "'exact'"),
    ("mesh.stiffness_waveform", "square", "'square'"),
    ("gears.drive_direction", 0, "got 0"),
    ("gears.drive_direction", 2, "got 2"),
]


@pytest.mark.parametrize("dotted, value, fragment", VALUE_CASES,
                         ids=[f"{d}={v!r}" for d, v, _ in VALUE_CASES])
def test_value_errors_name_key_and_accepted_range(dotted, value, fragment):
    section, key = dotted.split(".")
    raises_config_error(lambda: validate(_with(section, key, value)()), dotted, fragment, accepted(dotted))
    # the same through a dotted override on load_config (the pair form keeps the Python value as is)
    raises_config_error(lambda: load_config(overrides=[(dotted, value)]), dotted, accepted(dotted))


@pytest.mark.parametrize("override, fragments", [
    ("mesh.stiffness_mean=-1", ["mesh.stiffness_mean", "float in (0, +inf)"]),
    ("bearings.radial_stiffness=-5", ["bearings.radial_stiffness", "float in (0, +inf)"]),
    ("mesh.stiffness_mean=.nan", ["mesh.stiffness_mean", "not a finite number", "float in (0, +inf)"]),
    ("mesh.stiffness_mean=.inf", ["mesh.stiffness_mean", "not a finite number", "float in (0, +inf)"]),
    ("mesh.half_backlash=-1e-6", ["mesh.half_backlash", "float in [0, 0.001]"]),
    ("gears.pinion_teeth=4", ["gears.pinion_teeth", "int in [5, 500]"]),
    ("shafts.elements=0", ["shafts.elements", "int in [2, 200]"]),
    ("shafts.elements=7", ["shafts.elements", "odd count", "even int in [2, 200]"]),
    ("model.case=foo", ["model.case", "one of tooth_only, uncoupled, coupled"]),
    ("gears.drive_direction=0", ["gears.drive_direction", "one of 1, -1"]),
    ("shafts.poisson_ratio=0.5", ["shafts.poisson_ratio", "float in [0, 0.5)"]),
    ("gears.pinion_teeth=2.5", ["gears.pinion_teeth", "int in [5, 500]"]),
    ("mesh.stiffness_mean=true", ["mesh.stiffness_mean", "(bool)"]),
    ("mesh.stiffness_mean=stiff", ["mesh.stiffness_mean", "(str)"]),
])
def test_string_overrides_literal_accepted_text(override, fragments):
    """The same errors from command-line style overrides, with the accepted text spelled out literally."""
    raises_config_error(lambda: load_config(overrides=[override]), *fragments)


@pytest.mark.parametrize("overrides, fragments", [
    (["shafts.inner_diameter=0.05"], ["shafts.inner_diameter", "[0, shafts.outer_diameter = 0.05)"]),
    (["shafts.inner_diameter=0.06"], ["shafts.inner_diameter", "[0, shafts.outer_diameter = 0.05)"]),
    (["shafts.outer_diameter=0.03"], ["shafts.inner_diameter", "[0, shafts.outer_diameter = 0.03)"]),
    (["load.speed_rpm=10001"], ["load.speed_rpm", "(0, load.max_speed_rpm = 10000.0]"]),
    (["load.max_speed_rpm=3000"], ["load.speed_rpm", "(0, load.max_speed_rpm = 3000.0]"]),
    (["mesh.stiffness_amplitude=6e8"], ["mesh.stiffness_amplitude", "[0, mesh.stiffness_mean = 600000000.0)"]),
    (["mesh.stiffness_amplitude=7e8"], ["mesh.stiffness_amplitude", "[0, mesh.stiffness_mean = 600000000.0)"]),
    (["mesh.stiffness_mean=5e7"], ["mesh.stiffness_amplitude", "[0, mesh.stiffness_mean = 50000000.0)"]),
])
def test_consistency_errors_state_the_effective_range(overrides, fragments):
    # cross-parameter checks state the range that the other parameter imposes, not the static Param.accepted()
    raises_config_error(lambda: load_config(overrides=overrides), "accepted", *fragments)


@pytest.mark.parametrize("overrides", [
    ["gears.pinion_teeth=5"], ["gears.pinion_teeth=500"], ["shafts.elements=2"], ["shafts.elements=200"],
    ["shafts.poisson_ratio=0"], ["shafts.poisson_ratio=0.4999"], ["mesh.half_backlash=0"],
    ["mesh.half_backlash=1e-3"], ["mesh.stiffness_amplitude=0"], ["shafts.inner_diameter=0"],
    ["load.speed_rpm=10000"], ["gears.drive_direction=-1"], ["model.case=uncoupled"],
    ["model.fidelity=lumped"], ["mesh.stiffness_waveform=rectangular"], ["gears.wheel_mass=12.5"],
])
def test_boundary_values_accepted(overrides):
    load_config(overrides=overrides)


def test_accepted_text():
    assert SCHEMA["gears"]["pinion_teeth"].accepted() == "int in [5, 500]"
    assert SCHEMA["mesh"]["stiffness_mean"].accepted() == "float in (0, +inf)"
    assert SCHEMA["shafts"]["poisson_ratio"].accepted() == "float in [0, 0.5)"
    assert SCHEMA["mesh"]["half_backlash"].accepted() == "float in [0, 0.001]"
    assert SCHEMA["gears"]["pinion_mass"].accepted() == "float in (0, +inf) or null"
    assert SCHEMA["gears"]["drive_direction"].accepted() == "one of 1, -1"
    assert SCHEMA["model"]["case"].accepted() == "one of tooth_only, uncoupled, coupled"
    assert Param("float", "", "d").accepted() == "float in [-inf, +inf)"
    assert Param("float", "", "d", low=1, high=2, low_open=True, high_open=True).accepted() == "float in (1, 2)"


def test_config_error_is_value_error():
    assert issubclass(ConfigError, ValueError)
    with pytest.raises(ValueError, match=r"gears\.pinion_teeth"):
        load_config(overrides=["gears.pinion_teeth=4"])


def test_huge_int_for_float_key_is_config_error():
    raises_config_error(lambda: load_config(overrides=["mesh.stiffness_mean=1" + "0" * 400]),
                        "mesh.stiffness_mean", accepted("mesh.stiffness_mean"))


def test_non_string_unknown_key_is_config_error():
    raw = paper_raw()
    raw["gears"][1] = 2
    raises_config_error(lambda: validate(raw), "unknown key", "gears.1")


def test_non_string_unknown_section_is_config_error():
    raw = paper_raw()
    raw[1] = {}
    raises_config_error(lambda: validate(raw), "unknown section", "1")


# ----------------------------------------------------------------------------- 4. overrides

def test_override_forms_change_only_the_targeted_value():
    base = flatten(load_config())
    for overrides in (["mesh.half_backlash=4e-6"], [("mesh.half_backlash", 4e-6)], {"mesh.half_backlash": 4e-6},
                      ("mesh.half_backlash=4e-6",)):
        flat = flatten(load_config(overrides=overrides))
        assert flat["mesh.half_backlash"] == 4e-6 and type(flat["mesh.half_backlash"]) is float, overrides
        changed = {k for k in base if flat[k] != base[k]}
        assert changed == {"mesh.half_backlash"}, (overrides, changed)


def test_several_overrides_later_wins():
    cfg = load_config(overrides=["gears.pinion_teeth=30", ("gears.wheel_teeth", 60), "gears.pinion_teeth=31"])
    assert cfg["gears"]["pinion_teeth"] == 31 and cfg["gears"]["wheel_teeth"] == 60


@pytest.mark.parametrize("override, dotted, expected", [
    ("mesh.half_backlash=4e-6", "mesh.half_backlash", 4e-6),
    ("mesh.half_backlash = 4e-6", "mesh.half_backlash", 4e-6),
    ("gears.pinion_mass=null", "gears.pinion_mass", None),
    ("gears.pinion_mass=1.5", "gears.pinion_mass", 1.5),
    ("model.case=tooth_only", "model.case", "tooth_only"),
    ("gears.drive_direction=-1", "gears.drive_direction", -1),
    ("mesh.stiffness_mean=7e8", "mesh.stiffness_mean", 7e8),
])
def test_override_value_parsed_as_yaml(override, dotted, expected):
    section, key, value = parse_override(override)
    assert f"{section}.{key}" == dotted
    assert value == expected and type(value) is type(expected), (override, value)
    loaded = flatten(load_config(overrides=[override]))[dotted]
    assert loaded == expected and type(loaded) is type(expected)


def test_gears_pinion_mass_null_after_value():
    cfg = load_config(overrides=["gears.pinion_mass=2.0", "gears.pinion_mass=null"])
    assert cfg["gears"]["pinion_mass"] is None


@pytest.mark.parametrize("override, fragments", [
    ("mesh.half_backlash", ["'mesh.half_backlash'", "expected section.key=value"]),
    ("half_backlash=1", ["'half_backlash=1'", "key must be section.key"]),
    ("a.b.c=1", ["'a.b.c=1'", "key must be section.key"]),
    (".half_backlash=1", ["key must be section.key"]),
    ("mesh.=1", ["key must be section.key"]),
    ("=1", ["key must be section.key"]),
    ("meshes.half_backlash=1", ["unknown section 'meshes'", ", ".join(SCHEMA)]),
    ("mesh.backlash=1", ["unknown key 'mesh.backlash'", "accepted in 'mesh'", ", ".join(SCHEMA["mesh"])]),
    ("model.case=[a", ["'model.case=[a'", "not valid YAML"]),
])
def test_malformed_overrides(override, fragments):
    raises_config_error(lambda: parse_override(override), *fragments)
    raises_config_error(lambda: load_config(overrides=[override]), *fragments)


@pytest.mark.parametrize("pair, fragments", [
    (("half_backlash", 1), ["half_backlash", "key must be section.key"]),
    (("meshes.half_backlash", 1), ["unknown section 'meshes'"]),
    (("mesh.backlash", 1), ["unknown key 'mesh.backlash'"]),
])
def test_malformed_pair_and_mapping_overrides(pair, fragments):
    raises_config_error(lambda: load_config(overrides=[pair]), *fragments)
    raises_config_error(lambda: load_config(overrides=dict([pair])), *fragments)


def test_apply_overrides_does_not_mutate_input():
    raw = paper_raw()
    before = copy.deepcopy(raw)
    out = apply_overrides(raw, ["mesh.half_backlash=4e-6", ("gears.pinion_teeth", 30)])
    assert raw == before
    assert out["mesh"]["half_backlash"] == 4e-6 and out["gears"]["pinion_teeth"] == 30
    assert out["shafts"] == before["shafts"]


def test_validate_returns_normalised_copy_without_mutating_input():
    raw = paper_raw()
    raw["shafts"]["elements"] = 20.0
    before = copy.deepcopy(raw)
    cfg = validate(raw)
    assert raw == before and type(raw["shafts"]["elements"]) is float
    assert type(cfg["shafts"]["elements"]) is int
    cfg["mesh"]["half_backlash"] = 1.0
    assert raw["mesh"]["half_backlash"] == 6e-6


def test_override_into_null_section_is_config_error(tmp_path):
    text = DEFAULT_CONFIG_PATH.read_text()
    # drop the mesh section body: keep the 'mesh:' header only
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("mesh:"))
    end = next(i for i in range(start + 1, len(lines)) if lines[i] and not lines[i].startswith(" "))
    path = tmp_path / "null_mesh.yaml"
    path.write_text("\n".join(lines[:start] + ["mesh:"] + lines[end:]) + "\n")
    assert read_yaml(path)["mesh"] is None
    raises_config_error(lambda: load_config(path), "missing section 'mesh'")   # passes today
    raises_config_error(lambda: load_config(path, overrides=["mesh.half_backlash=1e-6"]), "mesh")


# ----------------------------------------------------------------------------- 5. files

def test_edited_copy_of_paper_yaml_loads(tmp_path):
    text = DEFAULT_CONFIG_PATH.read_text()
    edited = text.replace("half_backlash: 6.0e-6", "half_backlash: 3.0e-6").replace(
        "case: coupled", "case: uncoupled")
    assert edited.count("half_backlash: 3.0e-6") == 1 and "case: uncoupled" in edited
    path = tmp_path / "edited.yaml"
    path.write_text(edited)
    base = flatten(load_config())
    flat = flatten(load_config(path))
    assert flat["mesh.half_backlash"] == 3e-6
    assert flat["model.case"] == "uncoupled"
    assert {k for k in base if flat[k] != base[k]} == {"mesh.half_backlash", "model.case"}
    # overrides apply on top of the file
    assert load_config(str(path), overrides=["mesh.half_backlash=5e-6"])["mesh"]["half_backlash"] == 5e-6


def test_invalid_value_in_file_names_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(DEFAULT_CONFIG_PATH.read_text().replace("elements: 20", "elements: 0"))
    raises_config_error(lambda: load_config(path), "shafts.elements", "int in [2, 200]")


def test_missing_file(tmp_path):
    path = tmp_path / "nope" / "missing.yaml"
    raises_config_error(lambda: load_config(path), "not found", str(path))
    raises_config_error(lambda: read_yaml(str(path)), str(path))


def test_directory_is_not_a_config_file(tmp_path):
    raises_config_error(lambda: load_config(tmp_path), str(tmp_path))


@pytest.mark.parametrize("content", ["- a\n- b\n", "just a string\n", "42\n", "", "# only a comment\n"])
def test_non_mapping_file(tmp_path, content):
    path = tmp_path / "list.yaml"
    path.write_text(content)
    raises_config_error(lambda: load_config(path), str(path), "mapping")


def test_invalid_yaml_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("mesh: [1, 2\n")
    raises_config_error(lambda: load_config(path), str(path), "not valid YAML")


def test_partial_file_reports_missing_section(tmp_path):
    path = tmp_path / "partial.yaml"
    path.write_text("model:\n  case: coupled\n  fidelity: fe\n")
    raises_config_error(lambda: load_config(path), "missing section 'gears'")


# ----------------------------------------------------------------------------- 6. int / float normalisation

@pytest.mark.parametrize("override, dotted, expected", [
    ("shafts.elements=20.0", "shafts.elements", 20),
    ("gears.pinion_teeth=2.3e1", "gears.pinion_teeth", 23),
    ("solver.substeps=4.0", "solver.substeps", 4),
    ("gears.drive_direction=-1.0", "gears.drive_direction", -1),
])
def test_int_valued_float_normalised_to_int(override, dotted, expected):
    value = flatten(load_config(overrides=[override]))[dotted]
    assert value == expected and type(value) is int, (override, value)


@pytest.mark.parametrize("override, dotted, expected", [
    ("mesh.stiffness_mean=600000000", "mesh.stiffness_mean", 6e8),
    ("mesh.te_phase=0", "mesh.te_phase", 0.0),
    ("bearings.damping=1000", "bearings.damping", 1000.0),
    ("gears.pinion_mass=2", "gears.pinion_mass", 2.0),
])
def test_int_for_float_key_normalised_to_float(override, dotted, expected):
    value = flatten(load_config(overrides=[override]))[dotted]
    assert value == expected and type(value) is float, (override, value)


def test_all_float_keys_are_floats_and_int_keys_ints():
    flat = flatten(load_config())
    for s, params in SCHEMA.items():
        for k, p in params.items():
            v = flat[f"{s}.{k}"]
            if v is None:
                assert p.nullable, (s, k)
                continue
            want = {"float": float, "int": int, "str": str, "bool": bool}[p.kind]
            assert type(v) is want, (s, k, v)


# ----------------------------------------------------------------------------- 7. schema sanity

def test_schema_declarations():
    assert SCHEMA, "empty schema"
    for section, params in SCHEMA.items():
        assert re.fullmatch(r"[a-z_]+", section), section
        assert params, section
        for key, p in params.items():
            name = f"{section}.{key}"
            assert re.fullmatch(r"[a-z0-9_]+", key), name
            assert isinstance(p, Param), name
            assert isinstance(p.description, str) and p.description.strip(), name
            assert p.kind in {"float", "int", "str", "bool"}, name
            assert isinstance(p.unit, str), name
            if p.kind == "str":
                assert p.choices, f"{name}: a str parameter needs choices"
            if p.low is not None and p.high is not None:
                assert p.low < p.high or (p.low == p.high and not (p.low_open or p.high_open)), name
            if p.choices is not None:
                assert len(set(p.choices)) == len(p.choices), name
            assert p.accepted(), name


def test_an_edited_config_file_is_read_again(tmp_path):
    path = tmp_path / "model.yaml"
    text = DEFAULT_CONFIG_PATH.read_text()
    path.write_text(text)
    assert read_yaml(path)["load"]["input_torque"] == paper_raw()["load"]["input_torque"]
    raw = yaml.safe_load(text)
    raw["load"]["input_torque"] = 123.5
    path.write_text(yaml.safe_dump(raw))
    assert read_yaml(path)["load"]["input_torque"] == 123.5
    assert load_config(path)["load"]["input_torque"] == 123.5


def test_read_and_overridden_configs_are_independent_copies():
    first = paper_raw()
    first["load"]["input_torque"] = -1.0
    first["extra"] = {"nested": [1, 2]}
    assert paper_raw()["load"]["input_torque"] != -1.0 and "extra" not in paper_raw()
    out = apply_overrides(first, ["load.input_torque=7"])
    out["extra"]["nested"].append(3)
    assert first["extra"]["nested"] == [1, 2] and first["load"]["input_torque"] == -1.0
    assert out["load"]["input_torque"] == 7
