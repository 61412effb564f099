#!/usr/bin/env bash
# Runs every test of the workspace: unit tests, the Rust integration tests over real loopback
# sockets, and (once they exist) the pymavlink/MAVSDK interoperability suite in tests/interop/.
# It sets up what it needs itself; the same command runs in CI (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo test (workspace)"
cargo test --workspace --locked --all-targets

echo "== all tests passed"
