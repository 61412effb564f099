#!/usr/bin/env bash
# The libFuzzer targets of fuzz/ (docs/fuzzing.md), on the stable toolchain.
#
#   tests/fuzz.sh build             build every target (coverage-instrumented, no sanitizer)
#   tests/fuzz.sh smoke [SECONDS]   build, then run each target for SECONDS (default 10) from its
#                                   seed corpus; non-zero on any crash. Part of tests/run.sh.
#   tests/fuzz.sh long TARGET RUNS  RUNS executions of TARGET with a growing corpus under
#                                   target/fuzz/corpus/TARGET (nightly + ASan through `cargo fuzz`
#                                   if both are installed, else the same stable build)
#   tests/fuzz.sh repro TARGET FILE run one input (a crash file) through TARGET
#
# No nightly needed: libfuzzer-sys builds libFuzzer with the system C++ compiler, and the coverage
# instrumentation cargo-fuzz asks rustc for (`-Cpasses=sancov-module` and the sanitizer-coverage LLVM
# options) are stable codegen flags. Only AddressSanitizer (-Zsanitizer) is nightly-only; the
# workspace forbids unsafe code, so it has little to find here.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

TARGETS=(vehicle_stream companion_frames parm wpl vehicle_toml xdot_rows runs_csv)
HOST=$(rustc -vV | sed -n 's/^host: //p')
# Its own target directory: the instrumented build must not thrash the workspace's.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}/fuzz"
BIN="$CARGO_TARGET_DIR/$HOST/release"

# As cargo-fuzz (`cargo fuzz build -s none`): sancov inline 8-bit counters, PC table, compare
# tracing, stack depth; `--cfg fuzzing`. `--target` keeps the flags off build scripts and proc macros.
FLAGS="--cfg fuzzing -Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4"
FLAGS+=" -Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table"
FLAGS+=" -Cllvm-args=-sanitizer-coverage-trace-compares -Cllvm-args=-sanitizer-coverage-stack-depth"

build() {
  echo "== fuzz: building ${TARGETS[*]} ($(rustc --version), $CARGO_TARGET_DIR)"
  RUSTFLAGS="$FLAGS" cargo build --manifest-path fuzz/Cargo.toml --locked --release --target "$HOST" --bins
}

# run TARGET SECONDS CORPUS_DIR... : libFuzzer on a scratch copy of the corpus; logs under target/.
run() {
  local t=$1 secs=$2
  shift 2
  local log="$CARGO_TARGET_DIR/logs/$t.log" art="$CARGO_TARGET_DIR/artifacts/$t/"
  mkdir -p "$(dirname "$log")" "$art"
  if ! "$BIN/$t" -max_total_time="$secs" -print_final_stats=1 -rss_limit_mb=1024 -timeout=10 \
    -artifact_prefix="$art" "$@" >"$log" 2>&1; then
    echo "== fuzz: $t FAILED (log $log, inputs in $art):"
    grep -v '^#\|^INFO:\|^\s*$' "$log" | head -40 || true
    return 1
  fi
  echo "   $t: $(grep -o '^stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$') runs," \
    "$(grep -o '^stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$')/s," \
    "$(grep -o 'cov: [0-9]* ft: [0-9]*' "$log" | tail -1)"
}

case "${1:-smoke}" in
  build) build ;;
  smoke)
    secs=${2:-10}
    build
    echo "== fuzz: each target for $secs s from fuzz/corpus/ (no sanitizer)"
    fail=0
    for t in "${TARGETS[@]}"; do
      work="$CARGO_TARGET_DIR/smoke-corpus/$t"
      rm -rf "$work" && mkdir -p "$work"
      run "$t" "$secs" "$work" "fuzz/corpus/$t" || fail=1
    done
    exit $fail
    ;;
  long)
    t=${2:?target}
    runs=${3:-10000000}
    corpus="$CARGO_TARGET_DIR/corpus/$t"
    mkdir -p "$corpus" "$CARGO_TARGET_DIR/artifacts/$t"
    if cargo fuzz --version >/dev/null 2>&1 && rustup toolchain list | grep -q '^nightly'; then
      echo "== fuzz: $t, $runs runs, nightly + AddressSanitizer (cargo fuzz)"
      cargo +nightly fuzz run --fuzz-dir fuzz "$t" "$corpus" "fuzz/corpus/$t" -- -runs="$runs" -print_final_stats=1
    else
      build
      echo "== fuzz: $t, $runs runs, stable build without sanitizer"
      "$BIN/$t" -runs="$runs" -print_final_stats=1 -rss_limit_mb=2048 -timeout=10 \
        -artifact_prefix="$CARGO_TARGET_DIR/artifacts/$t/" "$corpus" "fuzz/corpus/$t"
    fi
    ;;
  repro)
    t=${2:?target}
    build
    "$BIN/$t" "${3:?input file}"
    ;;
  *)
    echo "usage: $0 build | smoke [SECONDS] | long TARGET [RUNS] | repro TARGET FILE" >&2
    exit 2
    ;;
esac
