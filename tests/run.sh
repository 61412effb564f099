#!/usr/bin/env bash
# Runs every test of the workspace: the formatting and clippy gates, unit tests, the Rust
# integration tests over real loopback sockets (UDP, TCP, a pseudo-terminal pair for serial), the
# LMI design tests, doc tests, a short smoke run of every fuzz target (tests/fuzz.sh), the
# pymavlink/MAVSDK/MAVProxy interoperability suite in tests/interop/, and a campaign sharded through
# a one-node Slurm (tests/cluster/slurm.sh).
# It sets up what it needs itself; the same command runs in CI (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."

# The `design` feature (LMI solve with clarabel) links the system OpenBLAS (docs/lmi.md §1).
if ! ldconfig -p 2>/dev/null | grep -q 'libopenblas\.so '; then
  echo "== installing libopenblas-dev (for auvspeed's design feature)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libopenblas-dev
fi
export OPENBLAS_NUM_THREADS=1

echo "== formatting and lints (rustfmt.toml, [workspace.lints], clippy -D warnings)"
cargo fmt --all --check
cargo clippy --workspace --locked --all-targets --all-features -- -D warnings
# the fuzz crate is a workspace of its own (fuzz/Cargo.toml): neither of the above reaches it. Linted
# on stable without the coverage flags of tests/fuzz.sh (a check needs no instrumentation).
cargo clippy --manifest-path fuzz/Cargo.toml --locked --all-targets -- -D warnings

echo "== cargo test (workspace, with the LMI design feature), then the doc tests"
cargo test --workspace --locked --all-targets --features auvspeed/design
cargo test --workspace --locked --doc --features auvspeed/design
echo "== the flight binary without the simulator (auvspeed --no-default-features)"
cargo check --locked -p auvspeed --no-default-features --all-targets
echo "== fuzz: smoke run of each libFuzzer target (docs/fuzzing.md)"
tests/fuzz.sh smoke 10

# ---- interop (issue 5): pymavlink / MAVSDK / MAVProxy against auv-sitl + auvspeed run ------------------
# Two pinned venvs (MAVSDK 3.x and 4.x are both the PyPI package `mavsdk`), reused while their
# requirement files are unchanged; MAVProxy installed with --no-deps (see tests/interop/requirements-nodeps.txt).
echo "== interop: release binaries and python environments"
cargo build --release --locked -p auv-sitl -p auvspeed
tests/interop/setup_venv.sh .venv/interop tests/interop/requirements.txt tests/interop/requirements-nodeps.txt
tests/interop/setup_venv.sh .venv/interop-mavsdk4 tests/interop/requirements-mavsdk4.txt
echo "== interop: pymavlink 2.4.50, MAVSDK 3.17.4, MAVProxy 1.8.75, serial, signing, tests/ground examples"
PATH="$PWD/.venv/interop/bin:$PATH" .venv/interop/bin/python -m pytest -p no:cacheprovider -q -rxXs \
  tests/interop --ignore=tests/interop/test_mavsdk4.py
echo "== interop: MAVSDK 4.1.0 (native binding)"
.venv/interop-mavsdk4/bin/python -m pytest -p no:cacheprovider -q -rxXs tests/interop/test_mavsdk4.py
# ---- end interop ---------------------------------------------------------------------------------------

# ---- the batch engine (issue 24 §3): a campaign sharded through a one-node Slurm on loopback -----------
echo "== slurm: tests/cluster/slurm.sh (installs slurm-wlm and munge if missing)"
slurm_rc=0
tests/cluster/slurm.sh || slurm_rc=$?
if [ "$slurm_rc" = 77 ]; then
  echo "== slurm: SKIPPED: the packages cannot be installed here (the reason is printed above)"
elif [ "$slurm_rc" != 0 ]; then
  exit "$slurm_rc"
fi

echo "== all tests passed"
