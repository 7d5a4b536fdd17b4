#!/usr/bin/env bash
# The whole test suite: unit tests, SITL protocol tests, MAVSDK, dashboard, and the end-to-end
# missions over UDP loopback. Extra arguments go to pytest (e.g. -k mavsdk, -m "not integration").
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$ROOT"
exec "$PY" -m pytest "$@"
