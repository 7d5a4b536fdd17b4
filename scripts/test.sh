#!/usr/bin/env bash
# The whole test suite: unit tests, SITL protocol tests, MAVSDK, dashboard, and the end-to-end
# missions over UDP loopback. Extra arguments go to pytest (e.g. -k mavsdk, -m "not integration").
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$ROOT"
# Two workers (TEST_WORKERS=0: one process), each taking whole test files (--dist loadfile: a
# module's shared flight is flown once). Lockstep outcomes do not depend on the load this adds.
exec "$PY" -m pytest -n "${TEST_WORKERS:-2}" --dist loadfile "$@"
