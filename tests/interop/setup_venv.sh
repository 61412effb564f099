#!/usr/bin/env bash
# setup_venv.sh VENV_DIR REQUIREMENTS [NODEPS_REQUIREMENTS]
# Creates VENV_DIR with python3 -m venv and installs the pinned requirements (and, with --no-deps, the
# second file). Skips everything when VENV_DIR/.interop-stamp holds the hash of the requirement files
# and of the Python version, so repeated runs cost nothing.
set -euo pipefail
venv="$1"; req="$2"; nodeps="${3:-}"
py="${PYTHON:-python3}"
stamp_want="$( { cat "$req"; [ -n "$nodeps" ] && cat "$nodeps"; "$py" --version; } | sha256sum | cut -d' ' -f1)"
if [ -x "$venv/bin/python" ] && [ "$(cat "$venv/.interop-stamp" 2>/dev/null)" = "$stamp_want" ]; then
  echo "   $venv up to date"
  exit 0
fi
echo "   creating $venv from $req${nodeps:+ + $nodeps (--no-deps)}"
rm -rf "$venv"
"$py" -m venv "$venv"
"$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$req"
if [ -n "$nodeps" ]; then
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps -r "$nodeps"
fi
echo "$stamp_want" > "$venv/.interop-stamp"
