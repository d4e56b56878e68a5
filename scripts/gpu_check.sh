#!/usr/bin/env bash
# A few epochs of both networks: the paper profile on CUDA beside the default profile on the CPU,
# on the same windows (the caches' when present, else random); seconds per epoch and val loss.
# Without CUDA it says so and times the CPU only. Options: see `scripts/gpu_check.sh --help`.
set -euo pipefail
cd "$(dirname "$0")/.."
python=.venv/bin/python
[ -x "$python" ] || python=python3
exec "$python" -m gears.bench.gpu "$@"
