"""Model presets the tests pin their operating points to, so that a change of the shipped default (a calibration)
does not move a test's regime under it."""

from pathlib import Path

CONFIGS = Path(__file__).resolve().parents[1] / "msg_configs"
# The paper's model at 100 N m, mesh damping ratio 0.07 and 2 % Rayleigh damping: teeth closed below about
# 5700 r/min, bearings far beyond their clearance. The physics tests written for that regime use it.
PAPER_100NM = CONFIGS / "paper_100Nm.yaml"
# The former calibrated default, 10.15 N m, xi 0.055, 0.889 % Rayleigh: an impacting regime under load (the teeth
# part from about 1500 r/min, chaotic at 4000 r/min); the condition-monitoring study runs there.
PAPER_10NM = CONFIGS / "paper_10Nm.yaml"
