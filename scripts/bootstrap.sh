#!/usr/bin/env bash
# Creates .venv with the project and its test tools, once; re-installs when pyproject.toml changes.
# Sourced by the other scripts; sets PY to the environment's python.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="$VENV/bin/python"
stamp="$VENV/.installed-$(sha256sum "$ROOT/pyproject.toml" | cut -c1-16)"
if [ ! -f "$stamp" ]; then
  if ! command -v python3 >/dev/null; then
    echo "bootstrap: python3 (3.11 or newer) is needed" >&2
    exit 1
  fi
  python3 -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' || {
    echo "bootstrap: python3 is $(python3 --version 2>&1); 3.11 or newer is needed" >&2
    exit 1
  }
  echo "bootstrap: installing the project into $VENV (first run only)" >&2
  [ -x "$PY" ] || python3 -m venv "$VENV"
  log="$VENV/install.log"
  if ! { "$PY" -m pip install --upgrade pip && "$PY" -m pip install -e "$ROOT[test]"; } > "$log" 2>&1; then
    tail -n 30 "$log" >&2
    echo "bootstrap: installation failed; the full log is $log" >&2
    exit 1
  fi
  rm -f "$VENV"/.installed-*
  touch "$stamp"
fi
# The vehicles' 400 Hz hot path compiled with mypyc (vehicles/native.py); rebuilt when a compiled
# source changed. Without a C compiler the vehicles run interpreted: slower, the same numbers.
if ! "$PY" "$ROOT/scripts/build_native.py" --if-stale --check; then
  echo "bootstrap: compiling the vehicles' hot path (scripts/build_native.py, about a minute)" >&2
  "$PY" "$ROOT/scripts/build_native.py" || echo "bootstrap: going on with the interpreted vehicles" >&2
fi
export PY ROOT
