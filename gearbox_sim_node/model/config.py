"""Model configuration: the one declaration of every parameter, and its loader.

Each parameter is declared once in :data:`SCHEMA` (section, key, type, accepted range, unit, meaning).
``msg_configs/paper.yaml`` holds the values; :func:`load_config` reads a YAML file, applies dotted-key
overrides (``mesh.half_backlash=4e-6``) and validates the result against the schema. Everything else in the
package (the model, the CLI, the ROS node's parameter descriptors) reads parameters through this module.
"""

from __future__ import annotations

import copy
import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from ..signals import BEARING_NAMES

PACKAGE_DIR = Path(__file__).resolve().parent.parent
DEFAULT_CONFIG_PATH = PACKAGE_DIR / "msg_configs" / "paper.yaml"

CASES = ("tooth_only", "uncoupled", "coupled")
CASE_CODES = {name: code for code, name in enumerate(CASES)}  # the integer the numba kernel branches on
FIDELITIES = ("fe", "lumped")
WAVEFORMS = ("harmonic", "rectangular", "helical")


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``6e8`` and ``1.0e-6`` as floats (YAML 1.1 wants a dot and a signed exponent)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def yaml_load(text: str):
    return yaml.load(text, Loader=_Loader)


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


@dataclass(frozen=True)
class Param:
    """Declaration of one parameter.

    kind: "float", "int", "str" or "bool". ``low``/``high`` bound numbers (inclusive unless the matching
    ``*_open`` flag is set); ``choices`` bounds strings; ``nullable`` allows ``null`` (meaning "derive it").
    """

    kind: str
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    nullable: bool = False

    def accepted(self) -> str:
        if self.choices is not None:
            text = "one of " + ", ".join(str(c) for c in self.choices)
        elif self.kind in ("str", "bool"):
            text = {"str": "a string", "bool": "true or false"}[self.kind]
        else:
            lo = "-inf" if self.low is None else f"{self.low:g}"
            hi = "+inf" if self.high is None else f"{self.high:g}"
            opening = "(" if self.low_open else "["
            closing = ")" if self.high_open or self.high is None else "]"
            text = f"{self.kind} in {opening}{lo}, {hi}{closing}"
        return text + (" or null" if self.nullable else "")


def _pos(unit, description, **kw):  # strictly positive float
    return Param("float", unit, description, low=0.0, low_open=True, **kw)


def _nonneg(unit, description, **kw):
    return Param("float", unit, description, low=0.0, **kw)


def _fault_keys() -> dict[str, Param]:
    """The fault parameters (all healthy at 0): a root crack and a spall on one tooth of each gear, each gear's
    eccentricity, and the wear of each bearing."""
    keys: dict[str, Param] = {}
    for gear in ("pinion", "wheel"):
        keys[f"{gear}_crack_tooth"] = Param("int", "", f"0-based index of the cracked {gear} tooth (below the "
                                            f"{gear}'s tooth count)", low=0, high=1999)
        keys[f"{gear}_crack_severity"] = Param(
            "float", "", f"root crack of that {gear} tooth: crack depth over the depth at which the crack reaches "
                         f"the tooth's centre line (0: healthy)", low=0.0, high=1.0)
        keys[f"{gear}_spall_tooth"] = Param("int", "", f"0-based index of the spalled {gear} tooth (below the "
                                            f"{gear}'s tooth count)", low=0, high=1999)
        keys[f"{gear}_spall_width"] = Param("float", "", f"fraction of that {gear} tooth's contact path the spall "
                                                         f"covers, centred at the pitch point (0: healthy)",
                                            low=0.0, high=1.0)
        keys[f"{gear}_spall_depth"] = _nonneg("m", f"depth of the {gear} spall: profile deviation over its width "
                                                   f"(0: no added transmission error)", high=1e-4)
    for gear in ("pinion", "wheel"):
        keys[f"{gear}_eccentricity"] = _nonneg("m", f"offset of the {gear}'s pitch circle from its axis of "
                                                    f"rotation (0: healthy)", high=1e-4)
    for bearing in BEARING_NAMES:
        keys[f"{bearing}_wear"] = _nonneg("m", f"radial clearance added to bearing '{bearing}' by wear "
                                               f"(0: healthy)", high=1e-4)
    return keys


_FAULTS = _fault_keys()

SCHEMA: dict[str, dict[str, Param]] = {
    "model": {
        "case": Param("str", "", "nonlinearity case of paper section 3.2", choices=CASES),
        "fidelity": Param("str", "", "fe: finite-element gear-shaft-bearing model; lumped: 1-DOF DTE model",
                          choices=FIDELITIES),
    },
    "gears": {
        "pinion_teeth": Param("int", "", "tooth number of the driving gear", low=5, high=500),
        "wheel_teeth": Param("int", "", "tooth number of the driven gear", low=5, high=2000),
        "normal_module": _pos("m", "normal module m_n", high=0.1),
        "normal_pressure_angle_deg": Param("float", "deg", "normal pressure angle alpha_n", low=5.0, high=45.0),
        "helix_angle_deg": Param("float", "deg", "helix angle beta", low=0.0, high=45.0),
        "face_width": _pos("m", "face width", high=1.0),
        "addendum_coefficient": _pos("", "addendum / m_n", high=2.0),
        "dedendum_coefficient": _pos("", "dedendum / m_n of the basic rack", high=2.0),
        "density": _pos("kg/m^3", "density of the gear bodies"),
        "pinion_mass": _pos("kg", "pinion mass (null: solid disk)", nullable=True),
        "pinion_polar_inertia": _pos("kg m^2", "pinion polar inertia (null: solid disk)", nullable=True),
        "pinion_diametral_inertia": _pos("kg m^2", "pinion diametral inertia (null: solid disk)", nullable=True),
        "wheel_mass": _pos("kg", "wheel mass (null: solid disk)", nullable=True),
        "wheel_polar_inertia": _pos("kg m^2", "wheel polar inertia (null: solid disk)", nullable=True),
        "wheel_diametral_inertia": _pos("kg m^2", "wheel diametral inertia (null: solid disk)", nullable=True),
        "drive_direction": Param("int", "", "+1 drive flank (upper signs of Eq. 3), -1 reverse flank",
                                 choices=(1, -1)),
        "position_angle_deg": Param("float", "deg", "phi_0 of Eq. 2, wheel centre direction", low=-180.0,
                                    high=180.0),
    },
    "mesh": {
        "stiffness_mean": _pos("N/m", "mean mesh stiffness"),
        "stiffness_amplitude": _nonneg("N/m", "mesh stiffness amplitude (max-min)/2"),
        "stiffness_waveform": Param("str", "", "TVMS shape over a mesh period", choices=WAVEFORMS),
        "stiffness_scale": _pos("", "mesh stiffness coefficient s (K_m = s K_m(t))", high=100.0),
        "damping_ratio": _nonneg("", "mesh damping ratio xi", high=1.0),
        "half_backlash": _nonneg("m", "half tooth backlash b0", high=1e-3),
        "te_amplitude": _nonneg("m", "static transmission error amplitude e_m", high=1e-3),
        "te_phase": Param("float", "rad", "transmission error phase phi_1", low=-2 * math.pi, high=2 * math.pi),
    },
    "shafts": {
        "length": _pos("m", "shaft length (bearing to bearing)", high=10.0),
        "outer_diameter": _pos("m", "outer diameter", high=2.0),
        "inner_diameter": _nonneg("m", "inner diameter (0: solid)", high=2.0),
        "young_modulus": _pos("Pa", "Young's modulus"),
        "density": _pos("kg/m^3", "density"),
        "poisson_ratio": Param("float", "", "Poisson ratio", low=0.0, high=0.5, high_open=True),
        "elements": Param("int", "", "Timoshenko elements per shaft (even: gear at a node at mid-span)",
                          low=2, high=200),
        "rayleigh_damping_ratio": _nonneg("", "Rayleigh damping ratio at the first two flexible modes",
                                          high=0.5),
    },
    "bearings": {
        "radial_stiffness": _pos("N/m", "radial stiffness k_xx = k_yy"),
        "axial_stiffness": _pos("N/m", "axial stiffness k_zz"),
        "tilt_stiffness": _nonneg("N m/rad", "tilt stiffness k_theta_x = k_theta_y"),
        "damping": _nonneg("N s/m", "damping on x, y, z"),
        "radial_clearance": _nonneg("m", "radial clearance b1", high=1e-3),
        "axial_clearance": _nonneg("m", "axial clearance b2", high=1e-3),
        "radial_stiffness_scale": _pos("", "bearing stiffness coefficient r on k_xx, k_yy", high=100.0),
        "axial_stiffness_scale": _pos("", "bearing stiffness coefficient r on k_zz", high=100.0),
    },
    "load": {
        "input_torque": _nonneg("N m", "input torque on the pinion (the wheel carries the matching load)",
                                high=1e5),
        "speed_rpm": _pos("r/min", "pinion speed of a single run", high=1e5),
        "max_speed_rpm": _pos("r/min", "highest accepted pinion speed", high=1e5),
    },
    "solver": {
        "sample_rate_hz": Param("float", "Hz", "output sample rate (simulated time)", low=1000.0, high=1e7),
        "substeps": Param("int", "", "integration steps per output sample", low=1, high=1000),
        "modal_cutoff_hz": _pos("Hz", "highest retained linear mode frequency"),
        "implicit_bearings": Param("bool", "", "treat a bearing's cancelled spring implicitly while it is inside its "
                                               "clearance (more accurate at fine steps, slower; docs/solver.md)"),
        "static_correction": Param("bool", "", "add to the retained modes the truncated modes' static response to "
                                               "the mesh and bearing forces and the load (docs/solver.md)"),
        "max_displacement": _pos("m", "bound on nonlinear DOFs beyond which the run is declared diverged",
                                 high=1.0),
    },
    "faults": _FAULTS,
    "sensors": {
        "enabled": Param("bool", "", "compute the sensor channels (housing accelerometers, tachometers, shaft "
                                     "angles) at the DAQ rate, on topic gearbox/sensors"),
        "daq_rate_hz": Param("float", "Hz", "DAQ sample rate of the sensor channels, up to the solver's step rate "
                                            "(solver.sample_rate_hz x solver.substeps); typical: 20000, 25600, 51200",
                             low=1000.0, high=1e7),
        "anti_alias_passband_fraction": Param("float", "", "edge of the anti-alias filter's passband, as a fraction "
                                                           "of the DAQ rate", low=0.05, high=0.5, high_open=True),
        "anti_alias_stopband_fraction": Param("float", "", "edge of its stopband, as a fraction of the DAQ rate "
                                                           "(0.5: the DAQ's Nyquist frequency)", low=0.05, high=1.0),
        "anti_alias_ripple_db": _pos("dB", "its largest passband ripple (peak to peak)", high=3.0),
        "anti_alias_attenuation_db": Param("float", "dB", "its least attenuation in the stopband", low=20.0,
                                           high=150.0),
        "housing_rigid": Param("bool", "", "true: each housing moves with its bearing's journal (the paper's rigid "
                                           "ground seen from the journal); false: the housing transfer path below"),
        "housing_natural_frequency_hz": _pos("Hz", "natural frequency of the housing's sensor point on its bearing "
                                                   "(base-excited oscillator)", high=1e6),
        "housing_damping_ratio": _pos("", "damping ratio of that oscillator", high=1.0),
        "accel_sensitivity_mv_per_g": _pos("mV/g", "accelerometer sensitivity (1 g = 9.80665 m/s^2); with the "
                                                   "output range it sets the measurement range", high=1e5),
        "accel_output_range_v": _pos("V", "accelerometer output swing: the channel clips at +- this / sensitivity "
                                          "(null: no clipping)", high=100.0, nullable=True),
        "accel_noise_density_ug_per_sqrt_hz": _nonneg("ug/sqrt(Hz)", "accelerometer noise floor (white, "
                                                                     "referred to the input; 0: none)", high=1e6),
        "accel_highpass_hz": _nonneg("Hz", "-3 dB corner of the accelerometer's first-order high-pass (its "
                                           "low-frequency limit; 0: none)", high=1000.0),
        "accel_mounted_resonance_hz": _pos("Hz", "mounted resonance of the accelerometer (second order; null: "
                                                 "none)", high=1e6, nullable=True),
        "accel_mounted_damping_ratio": _pos("", "damping ratio of the mounted resonance", high=1.0),
        "noise_seed": Param("int", "", "seed of the accelerometer noise (runs with the same seed repeat)", low=0,
                            high=2**63 - 1),
        "tacho_pulse_width_deg": Param("float", "deg", "width of the tachometer's once-per-revolution pulse, in "
                                                       "shaft angle", low=0.0, low_open=True, high=180.0),
    },
}


def _check_value(section: str, key: str, value: Any) -> Any:
    """Validate one value against its declaration; return it normalised (int -> float where needed)."""
    return check_value(f"{section}.{key}", SCHEMA[section][key], value)


def check_value(name: str, p: Param, value: Any) -> Any:
    """Validate ``value`` against the declaration ``p`` of the parameter ``name``; return it normalised.
    Raises ConfigError naming the parameter, the value and the accepted range."""
    if value is None:
        if p.nullable:
            return None
        raise ConfigError(f"{name}: missing value; accepted: {p.accepted()}")
    if p.kind == "str":
        if not isinstance(value, str) or (p.choices is not None and value not in p.choices):
            raise ConfigError(f"{name}: got {value!r}; accepted: {p.accepted()}")
        return value
    if p.kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: got {value!r} ({type(value).__name__}); accepted: true or false")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name}: got {value!r} ({type(value).__name__}); accepted: {p.accepted()}")
    if p.kind == "int":
        if isinstance(value, float):
            if not value.is_integer():
                raise ConfigError(f"{name}: got {value!r}, not a whole number; accepted: {p.accepted()}")
            value = int(value)
        if p.choices is not None and value not in p.choices:
            raise ConfigError(f"{name}: got {value!r}; accepted: {p.accepted()}")
    else:
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(f"{name}: got a number too large for a float; accepted: {p.accepted()}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{name}: got {value!r}, not a finite number; accepted: {p.accepted()}")
    if p.low is not None and (value < p.low or (p.low_open and value == p.low)):
        raise ConfigError(f"{name}: got {value!r}, out of range; accepted: {p.accepted()}")
    if p.high is not None and (value > p.high or (p.high_open and value == p.high)):
        raise ConfigError(f"{name}: got {value!r}, out of range; accepted: {p.accepted()}")
    return value


def validate(raw: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Check a nested mapping against :data:`SCHEMA` and return a normalised deep copy."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"configuration must be a mapping of sections, got {type(raw).__name__}")
    unknown = sorted(str(k) for k in set(raw) - set(SCHEMA))
    if unknown:
        raise ConfigError(f"unknown section(s): {', '.join(unknown)}; accepted: {', '.join(SCHEMA)}")
    out: dict[str, dict[str, Any]] = {}
    for section, params in SCHEMA.items():
        values = raw.get(section)
        if not isinstance(values, Mapping):
            raise ConfigError(f"missing section '{section}' (keys: {', '.join(params)})")
        unknown = sorted(str(k) for k in set(values) - set(params))
        if unknown:
            raise ConfigError(f"unknown key(s) {', '.join(section + '.' + k for k in unknown)}; "
                              f"accepted in '{section}': {', '.join(params)}")
        missing = [k for k in params if k not in values]
        if missing:
            raise ConfigError("missing key(s) " + "; ".join(f"{section}.{k} (accepted: {params[k].accepted()})"
                                                            for k in missing))
        out[section] = {k: _check_value(section, k, values[k]) for k in params}
    _check_consistency(out)
    return out


def _check_consistency(cfg: dict[str, dict[str, Any]]) -> None:
    s = cfg["shafts"]
    if s["elements"] % 2:
        raise ConfigError(f"shafts.elements: got {s['elements']!r}, an odd count puts no node at mid-span for the "
                          f"gear; accepted: an even int in [2, 200]")
    if s["inner_diameter"] >= s["outer_diameter"]:
        raise ConfigError(f"shafts.inner_diameter: got {s['inner_diameter']!r}; accepted: "
                          f"[0, shafts.outer_diameter = {s['outer_diameter']!r})")
    if cfg["load"]["speed_rpm"] > cfg["load"]["max_speed_rpm"]:
        raise ConfigError(f"load.speed_rpm: got {cfg['load']['speed_rpm']!r}; accepted: "
                          f"(0, load.max_speed_rpm = {cfg['load']['max_speed_rpm']!r}]")
    teeth = {"pinion": cfg["gears"]["pinion_teeth"], "wheel": cfg["gears"]["wheel_teeth"]}
    for gear, n in teeth.items():
        for fault in ("crack", "spall"):
            key = f"{gear}_{fault}_tooth"
            if cfg["faults"][key] >= n:
                raise ConfigError(f"faults.{key}: got {cfg['faults'][key]!r}, beyond the {gear}'s {n} teeth; "
                                  f"accepted: an int in [0, {n - 1}]")
    _check_sensors(cfg)
    m = cfg["mesh"]
    if m["stiffness_amplitude"] >= m["stiffness_mean"]:
        raise ConfigError(f"mesh.stiffness_amplitude: got {m['stiffness_amplitude']!r}; accepted: "
                          f"[0, mesh.stiffness_mean = {m['stiffness_mean']!r}) so that k_m(t) stays positive")


def step_rate_hz(cfg: Mapping[str, Mapping[str, Any]]) -> float:
    """The solver's step rate, Hz: output sample rate x substeps."""
    return cfg["solver"]["sample_rate_hz"] * cfg["solver"]["substeps"]


def _check_sensors(cfg: dict[str, dict[str, Any]]) -> None:
    s = cfg["sensors"]
    rate = s["daq_rate_hz"]
    top = step_rate_hz(cfg)
    if rate > top:
        raise ConfigError(f"sensors.daq_rate_hz: got {rate!r}, above the solver's step rate; accepted: [1000, "
                          f"{top:g}] Hz (the step rate solver.sample_rate_hz x solver.substeps = "
                          f"{cfg['solver']['sample_rate_hz']:g} x {cfg['solver']['substeps']})")
    if s["anti_alias_stopband_fraction"] <= s["anti_alias_passband_fraction"]:
        raise ConfigError(f"sensors.anti_alias_stopband_fraction: got {s['anti_alias_stopband_fraction']!r}; "
                          f"accepted: (sensors.anti_alias_passband_fraction = {s['anti_alias_passband_fraction']!r}"
                          f", 1]")
    if s["accel_highpass_hz"] >= s["anti_alias_passband_fraction"] * rate:
        raise ConfigError(f"sensors.accel_highpass_hz: got {s['accel_highpass_hz']!r}; accepted: [0, "
                          f"{s['anti_alias_passband_fraction'] * rate:g}) Hz, below the anti-alias passband edge")
    # Each pulse must span a DAQ sample at the highest accepted speed, or the tachometer could miss revolutions.
    pulse_s = s["tacho_pulse_width_deg"] / 360.0 * 60.0 / cfg["load"]["max_speed_rpm"]
    if pulse_s < 1.0 / rate:
        need = 360.0 * cfg["load"]["max_speed_rpm"] / 60.0 / rate
        raise ConfigError(f"sensors.tacho_pulse_width_deg: got {s['tacho_pulse_width_deg']!r}, shorter than one DAQ "
                          f"sample at load.max_speed_rpm = {cfg['load']['max_speed_rpm']:g}; accepted: [{need:.4g}, "
                          f"180] deg at sensors.daq_rate_hz = {rate:g}")


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``section.key=value``; the value is parsed as YAML (numbers, null, strings)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected section.key=value")
    path, _, value_text = text.partition("=")
    parts = path.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"override {text!r}: key must be section.key, e.g. mesh.half_backlash")
    section, key = parts
    if section not in SCHEMA:
        raise ConfigError(f"override {text!r}: unknown section '{section}'; accepted: {', '.join(SCHEMA)}")
    if key not in SCHEMA[section]:
        raise ConfigError(f"override {text!r}: unknown key '{section}.{key}'; accepted in '{section}': "
                          f"{', '.join(SCHEMA[section])}")
    try:
        value = yaml_load(value_text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({exc})") from None
    return section, key, value


@functools.lru_cache(maxsize=32)
def _parsed_yaml(path: str, mtime_ns: int, size: int):
    # Keyed by the file's modification time and size as well, so that an edited file is read again; the
    # calibration loads the same config for each of its thousands of tasks.
    return yaml_load(Path(path).read_text())


_SCALARS = (str, int, float, bool, type(None))


def _copy_value(value):
    """A copy of one section (or value) of a raw config: a config is scalars in a mapping of sections, which
    copy faster this way than by deepcopy (a sweep copies its config at every step); anything else is deep-copied."""
    if isinstance(value, _SCALARS):
        return value
    if type(value) is dict:
        return {k: _copy_value(v) for k, v in value.items()}
    return copy.deepcopy(value)


def apply_overrides(raw: Mapping[str, Any], overrides: Iterable[str | tuple[str, Any]] | Mapping[str, Any]):
    """Return a copy of ``raw`` with overrides applied. Overrides are ``"a.b=v"`` strings, ``("a.b", v)`` pairs
    or a ``{"a.b": v}`` mapping."""
    cfg = {section: _copy_value(values) for section, values in raw.items()}
    if isinstance(overrides, str):
        overrides = [overrides]
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    for item in items:
        if isinstance(item, str):
            section, key, value = parse_override(item)
        else:
            dotted, value = item
            section, key, _ = parse_override(f"{dotted}=null")
        current = cfg.get(section)
        cfg[section] = dict(current) if isinstance(current, Mapping) else {}
        cfg[section][key] = value
    return cfg


def read_yaml(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        stat = path.stat()
        data = _copy_value(_parsed_yaml(str(path.resolve()), stat.st_mtime_ns, stat.st_size))
    except yaml.YAMLError as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {' '.join(str(exc).split())}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"config file {path} is not a text file (not UTF-8); accepted: a YAML file") from None
    except OSError as exc:
        raise ConfigError(f"config file {path} cannot be read ({exc.strerror or exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping of sections")
    return data


def load_config(path: str | Path | None = None, overrides=()) -> dict[str, dict[str, Any]]:
    """Read, override and validate a model configuration (default: the paper's, ``msg_configs/paper.yaml``)."""
    raw = read_yaml(DEFAULT_CONFIG_PATH if path is None else path)
    return validate(apply_overrides(raw, overrides))


def flatten(cfg: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """``{"mesh.half_backlash": 6e-6, ...}`` in schema order."""
    return {f"{s}.{k}": cfg[s][k] for s in SCHEMA for k in SCHEMA[s]}


def fault_values(cfg: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Every fault key of a config and its value, ``{"faults.pinion_crack_severity": 0.0, ...}`` in schema order:
    the fault state that ``fault_changed`` markers and the recordings' metadata carry."""
    return {f"faults.{k}": cfg["faults"][k] for k in SCHEMA["faults"]}
