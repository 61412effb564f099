#!/usr/bin/env bash
# Runs every test of the workspace: unit tests, the Rust integration tests over real loopback
# sockets (UDP, TCP, a pseudo-terminal pair for serial), the LMI design tests, and (once they exist)
# the pymavlink/MAVSDK interoperability suite in tests/interop/.
# It sets up what it needs itself; the same command runs in CI (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."

# The `design` feature (LMI solve with clarabel) links the system OpenBLAS (lmi-solver.md, variant B).
if ! ldconfig -p 2>/dev/null | grep -q 'libopenblas\.so '; then
  echo "== installing libopenblas-dev (for auvspeed's design feature)"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libopenblas-dev
fi
export OPENBLAS_NUM_THREADS=1

echo "== cargo test (workspace, with the LMI design feature)"
cargo test --workspace --locked --all-targets --features auvspeed/design

echo "== all tests passed"
