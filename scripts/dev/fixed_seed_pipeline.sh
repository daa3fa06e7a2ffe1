#!/bin/bash
# The fixed-seed pipeline a behaviour-preserving change must leave bit-identical (issue 33): source
# demos, synth decomposition, 20 generated button demos, a smoke training and a 4-episode evaluation.
# Run it on a checkout before and after the change, then compare the two folders:
#   scripts/dev/fixed_seed_pipeline.sh /path/to/old/checkout /tmp/before
#   scripts/dev/fixed_seed_pipeline.sh .                     /tmp/after
#   .venv/bin/python scripts/dev/same_outputs.py /tmp/before /tmp/after
# The checkout's own code runs (PYTHONPATH), with this checkout's .venv.
set -euo pipefail
ROOT=$(cd "$1" && pwd); OUT=$2
PY=${PY:-$(cd "$(dirname "$0")/../.." && pwd)/.venv/bin/python}
rm -rf "$OUT"; mkdir -p "$OUT"; OUT=$(cd "$OUT" && pwd)
cd "$ROOT"
export PYTHONPATH=$ROOT OMP_NUM_THREADS=1
atg() { "$PY" -m atg_maniskill.cli "$@"; }
atg demos button_pressing --out "$OUT/source"
atg decompose button_pressing --source "$OUT/source" --out "$OUT/skills"
atg generate button_pressing --num 20 --seed 0 --skills "$OUT/skills" --out "$OUT/gen" --workers 1 --no-progress
atg train "$OUT/gen" --out "$OUT/ckpt" --preset smoke --seed 0 --no-progress --no-log
atg evaluate "$OUT/ckpt" --episodes 4 --seed 0 --workers 1 --no-progress
