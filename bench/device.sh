#!/usr/bin/env bash
# On a CUDA machine, in one go: the test suite on cuda (the CUDA parity tests), then every benchmark
# suite on cpu and cuda.
#
#   bash bench/device.sh [--dry-run] [--quick] [SUITE ...]
#
# Run from anywhere inside a vibrotrack checkout. Steps (each under its own time limit, so the whole
# script stays within a few minutes; a step that fails or times out is reported and the next runs):
#   1. set up: Taichi and vibrotrack must import; if not, install them offline from the wheels in
#      $WHEELS (default ./.whl; see bench/README.md for the wheel list) into /tmp/vibrotrack-site;
#   2. VIBROTRACK_ARCH=cuda python -m pytest -q                        (limit $TEST_TIMEOUT s, default 180)
#   3. vibrotrack bench --arch cpu,cuda [--quick] [SUITE ...]   (limit $BENCH_TIMEOUT s per suite and
#      backend, default 90, and $BENCH_TOTAL s in all, default 330: an interrupted run keeps what it measured)
#      plus $BENCH_ARGS (e.g. BENCH_ARGS="--sizes vibration=256,512,1024")
#   4. results: bench/results/device/ (bench.json, bench.md, per-suite JSON, plots, logs); when $OUT is set,
#      bench.md, bench.json, the logs and a tarball of everything are copied there.
# Then, on the development machine: vibrotrack bench --from bench/results/device --write-docs
#
# --dry-run prints the commands and checks the checkout without running anything (works without a GPU).
# For a rehearsal elsewhere: TEST_ARCH (default cuda), BENCH_ARCHS (default cpu,cuda) and PYTEST_ARGS (extra
# pytest arguments, e.g. a test file) change what runs, e.g.
#   TEST_ARCH=cpu BENCH_ARCHS=cpu PYTEST_ARGS=tests/bench/test_bench_harness.py bash bench/device.sh --quick iir
set -uo pipefail

DRY=0
QUICK=()
SUITES=()
for arg in "$@"; do
  case "$arg" in
    --dry-run) DRY=1 ;;
    --quick) QUICK=(--quick) ;;
    -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
    -*) echo "device.sh: unknown option $arg" >&2; exit 2 ;;
    *) SUITES+=("$arg") ;;
  esac
done

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT" || exit 2
PY="${PYTHON:-python}"
WHEELS="${WHEELS:-$ROOT/.whl}"
TEST_TIMEOUT="${TEST_TIMEOUT:-180}"
BENCH_TIMEOUT="${BENCH_TIMEOUT:-90}"
BENCH_TOTAL="${BENCH_TOTAL:-330}"
RESULTS="$ROOT/bench/results/device"
TEST_ARCH="${TEST_ARCH:-cuda}"
BENCH_ARCHS="${BENCH_ARCHS:-cpu,cuda}"
read -r -a PYTEST_EXTRA <<< "${PYTEST_ARGS:-}"
read -r -a EXTRA <<< "${BENCH_ARGS:-}"
VT=("$PY" -c 'import sys; from vibrotrack.pipeline.cli import main; sys.exit(main())')  # the vibrotrack command
STATUS=0

say() { printf '\n== %s\n' "$*"; }
run() {  # run a command (or print it in a dry run); keep going when it fails
  printf '+ %s\n' "$*"
  if [ "$DRY" = 1 ]; then return 0; fi
  "$@"
  local rc=$?
  if [ $rc -ne 0 ]; then echo "device.sh: step failed with status $rc: $*" >&2; STATUS=1; fi
  return 0
}

for f in bench/runner.py bench/schema.json pyproject.toml tests/conftest.py; do
  [ -f "$f" ] || { echo "device.sh: $ROOT/$f missing: run this from a vibrotrack checkout" >&2; exit 2; }
done
if [ "$DRY" = 0 ]; then mkdir -p "$RESULTS"; fi

say "device"
if command -v nvidia-smi >/dev/null 2>&1; then
  run nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
elif [ "$DRY" = 1 ]; then
  echo "(dry run: no nvidia-smi here)"
else
  echo "device.sh: nvidia-smi not found: this does not look like a CUDA machine" >&2; STATUS=1
fi

say "setup"
if ! "$PY" -c "import taichi, vibrotrack.kernels, jsonschema" >/dev/null 2>&1; then
  if compgen -G "$WHEELS/*.whl" >/dev/null; then
    run "$PY" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
      --target /tmp/vibrotrack-site "$WHEELS"/*.whl
    export PYTHONPATH="/tmp/vibrotrack-site${PYTHONPATH:+:$PYTHONPATH}"
  fi
  if ! "$PY" -c "import vibrotrack.kernels" >/dev/null 2>&1; then
    # offline install of this checkout (setuptools and wheel are needed, no index)
    run "$PY" -m pip install -q --no-index --no-deps --no-build-isolation --target /tmp/vibrotrack-site "$ROOT"
    export PYTHONPATH="/tmp/vibrotrack-site${PYTHONPATH:+:$PYTHONPATH}"
  fi
fi
run "$PY" -c "import taichi, numpy, scipy, cv2, jsonschema, vibrotrack.kernels as k; print('taichi', taichi.__version__, 'numpy', numpy.__version__, 'archs', k.probe_archs(('cpu', 'cuda')))"

say "tests on $TEST_ARCH (limit ${TEST_TIMEOUT} s)"
TEST_CMD=(env VIBROTRACK_ARCH="$TEST_ARCH" timeout "$TEST_TIMEOUT" "$PY" -m pytest -q -p no:cacheprovider "${PYTEST_EXTRA[@]}")
if [ "$DRY" = 1 ]; then
  run "${TEST_CMD[@]}"
else
  printf '+ %s\n' "${TEST_CMD[*]}"
  "${TEST_CMD[@]}" 2>&1 | tee "$RESULTS/tests-$TEST_ARCH.log"
  rc=${PIPESTATUS[0]}
  if [ "$rc" -ne 0 ]; then echo "device.sh: tests on $TEST_ARCH: status $rc (124 = time limit)" >&2; STATUS=1; fi
fi

say "benchmarks on $BENCH_ARCHS (limit ${BENCH_TIMEOUT} s per suite and backend, ${BENCH_TOTAL} s in all)"
BENCH_CMD=("${VT[@]}" bench --arch "$BENCH_ARCHS" --out "$RESULTS" --timeout "$BENCH_TIMEOUT" "${QUICK[@]}" "${EXTRA[@]}" "${SUITES[@]}")
if [ "$DRY" = 1 ]; then
  run timeout "$BENCH_TOTAL" "${BENCH_CMD[@]}"
  echo "suites found: $("${VT[@]}" bench --list | tr '\n' ' ')"
else
  printf '+ timeout %s %s\n' "$BENCH_TOTAL" "${BENCH_CMD[*]}"
  PYTHONUNBUFFERED=1 timeout "$BENCH_TOTAL" "${BENCH_CMD[@]}" > "$RESULTS/bench-stdout.md" 2> >(tee "$RESULTS/bench.log" >&2)
  rc=$?
  if [ "$rc" -ne 0 ]; then echo "device.sh: benchmarks: status $rc (124 = time limit; see bench.log)" >&2; STATUS=1; fi
  if [ "$rc" -eq 124 ] && [ -f "$RESULTS/bench.json" ]; then  # tables and plots of what was measured
    run "${VT[@]}" bench --from "$RESULTS" > /dev/null
  fi
fi

say "results"
if [ -n "${OUT:-}" ]; then
  run mkdir -p "$OUT"
  for f in bench.md bench.json "tests-$TEST_ARCH.log" bench.log; do
    if [ "$DRY" = 1 ] || [ -f "$RESULTS/$f" ]; then run cp "$RESULTS/$f" "$OUT/$f"; fi
  done
  run tar -czf "$OUT/device-results.tar.gz" -C "$ROOT/bench/results" device
fi
echo "results in $RESULTS${OUT:+ (copied to $OUT)}; then: vibrotrack bench --from bench/results/device --write-docs"
exit $STATUS
