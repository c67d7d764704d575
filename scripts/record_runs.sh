#!/bin/bash
# The fixed-seed runs whose records a refactor must leave unchanged (scripts/compare_records.py):
#   scripts/record_runs.sh OUT [SRC]   (SRC: a checkout whose src/ to run, default this one)
# About 2 min on 2 cores.
set -euo pipefail
OUT=$1
SRC=${2:-$(cd "$(dirname "$0")/.." && pwd)}
mkdir -p "$OUT"
export PYTHONPATH=$SRC/src MUJOCO_GL=egl
PY=${PYTHON:-$(dirname "$0")/../.venv/bin/python}
run() { "$PY" -m ballcatch.cli "$@" --no-progress --workers 2; }
run campaign --n 16 --distribution paper --seed 1 --perception synthetic --out "$OUT/campaign_synth"
run campaign --n 16 --distribution close --seed 2 --perception ideal --out "$OUT/campaign_ideal"
run faults --n 1 --seed 16 --perception ideal --out "$OUT/faults"
run oracle --n 6 --seed 3 --replay --out "$OUT/oracle"
run experiment mismatch --n 3 --drag-scales 1,2 --seed 17 --perception ideal --out "$OUT/mismatch"
run experiment envelope --n-per-bin 1 --seed 15 --top-speed 5.5 --perception ideal --out "$OUT/envelope"
