#!/usr/bin/env bash
# The main job on a fresh machine: set up, describe the model, list its modes, and simulate the paper's
# coupled case at a periodic and at an impacting speed, writing the signals to out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 101 ))}"
mkdir -p out
.venv/bin/gearbox-sim describe
.venv/bin/gearbox-sim modes --count 16
.venv/bin/gearbox-sim run --speed-rpm 4000 --out out/run_4000rpm.npz
.venv/bin/gearbox-sim run --speed-rpm 8000 --out out/run_8000rpm.npz
