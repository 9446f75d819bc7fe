#!/usr/bin/env bash
# Regenerate sample_logs/: the paper's three experiments (Figs. 11-13, Tables II-IV), each as CSV and as
# ROS 2 MCAP holding the same data. Deterministic: the same commands give byte-identical files.
# Usage: scripts/make_sample_logs.sh   (from anywhere; needs `tiltlog` on PATH, or set TILTLOG=...)
set -euo pipefail
cd "$(dirname "$0")/.."
TILTLOG=${TILTLOG:-tiltlog}
out=sample_logs

# 60 s each, default rig (RigConfig defaults: CMPS10-like tilt sensor updating at 75 Hz, read at 100 Hz;
# MLX90609-like gyro through a 10-bit ADC at 100 Hz; 4000-count encoder at 100 Hz; truth at 100 Hz).
for profile in one-direction swing fast; do
    name=${profile//-/_}
    "$TILTLOG" simulate "$profile" --duration-s 60 --seed 0 -o "$out/$name.csv"
    "$TILTLOG" simulate "$profile" --duration-s 60 --seed 0 --ros2 -o "$out/$name.mcap"
done
ls -l "$out"/*.csv "$out"/*.mcap
