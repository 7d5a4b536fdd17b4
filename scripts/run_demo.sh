#!/usr/bin/env bash
# The main job: the default mission (Liao 2014 reconfiguration, three quads) with fleet, GCS and
# dashboard. Prints the dashboard URL. Extra arguments go to `gcs run` (e.g. --speedup 5).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
cd "$ROOT"
exec "$PY" -m gcs run mission_files/liao2014_reconfiguration.yaml --keep-dashboard "$@"
