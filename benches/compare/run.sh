#!/usr/bin/env bash
# Side-by-side speed of anatomik, biorbd and OpenSim (benches/compare/run.py). Makes a venv with
# biorbd and opensim from PyPI in target/bench-venv (or uses $ANATOMIK_BENCH_VENV), builds the
# release binary, and runs every case. A benchmark, not a test: CI does not run it.
#   benches/compare/run.sh [--repeats 5] [--cases leg,walker,subject01] [--json out.json]
set -euo pipefail
cd "$(dirname "$0")/../.."
VENV="${ANATOMIK_BENCH_VENV:-target/bench-venv}"
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q biorbd==1.12.4 opensim==4.6 ezc3d numpy
fi
cargo build --release --quiet
exec "$VENV/bin/python" benches/compare/run.py "$@"
