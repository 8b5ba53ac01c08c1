#!/usr/bin/env bash
# One command on a machine with a GPU: the backend-parity suite (every backend this machine
# has, CUDA included, each per realisation against the CPU), the README's main job on CUDA
# (the quickstart campaign, 2048 realisations, sigma_P beside the frequency domain) and the
# campaign rates on the GPU beside the CPU, within TIME_LIMIT seconds in all (default 540).
#
#   TIME_LIMIT=540 OUT=/some/folder benchmarks/device_check.sh
#
# Run it in the root of a checkout whose Python (PYTHON, default python3) has the project's
# dependencies (taichi, numpy, scipy, xarray, zarr, pytest); nothing is installed. Each
# step's output goes to OUT (default: a new temporary folder): device.txt, parity.txt,
# quickstart_cuda.json, rates_<arch>.json. A step that runs out of its share of the time is cut
# (exit 124 in summary.txt) and the next one still runs.
set -uo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
limit="${TIME_LIMIT:-540}"
out="${OUT:-$(mktemp -d)}"
mkdir -p "$out"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
  XDG_RUNTIME_DIR="$(mktemp -d)"
  export XDG_RUNTIME_DIR
fi
step() {  # step NAME SHARE_PERCENT COMMAND...: run COMMAND with SHARE% of the limit
  local name="$1" share="$2"
  shift 2
  local t0=$SECONDS
  timeout "$((limit * share / 100))" "$@" > "$out/$name" 2>&1
  local code=$?
  echo "$name: exit $code, $((SECONDS - t0)) s" | tee -a "$out/summary.txt"
}
{ nvidia-smi -L 2>&1 || true
  "$PYTHON" -c "import taichi_rail.devices as d; print(d.describe())"; } > "$out/device.txt" 2>&1
step parity.txt 40 "$PYTHON" -m pytest -q -p no:cacheprovider -m "slow or not slow" \
  tests/backends
step quickstart_cuda.json 15 "$PYTHON" -m ensembles.cli run ensembles/campaigns/quickstart.toml \
  --arch cuda --json
step rates_cuda.json 25 "$PYTHON" -m benchmarks.device_rates --arch cuda --json
step rates_cpu.json 15 "$PYTHON" -m benchmarks.device_rates --arch cpu --scale 0.125 --json
echo "results in $out"
