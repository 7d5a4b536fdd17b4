#!/usr/bin/env bash
# Start SITL vehicles in the background, print their endpoints, stop them with --stop.
#
#   scripts/launch_fleet.sh MISSION.yaml [--clock lockstep|wall] [--speedup K] [--base-port P] [--qgc]
#   scripts/launch_fleet.sh -n N [--vehicle quad|plane] [--plane-model low_order|6dof] [--dialect px4|ardupilot]
#                           [--clock wall|lockstep] [--speedup K] [--base-port P] [--qgc]
#   scripts/launch_fleet.sh --stop
#   (either form also takes --signing-key-file FILE: MAVLink 2 signing with the key in FILE)
#
# Vehicle k (0-based) is sysid k+1 and streams to UDP 127.0.0.1:(base+k), base 14540 like PX4
# SITL; --qgc also streams every vehicle to 14550 for QGroundControl. A mission's planes are the
# ones `gcs run` would start: their plane_model, in flight at takeoff_alt_m (plane_start:
# airborne) or on the ground (runway); -n N --vehicle plane starts N on the ground. With a
# mission the clock is lockstep: the vehicles wait (simulated time stands still) until the GCS
# flies them with
#   python -m gcs run MISSION.yaml --attach
# With -n the clock is wall (MAVSDK, QGroundControl and MAVProxy fly them at --speedup); fly a
# wall-clock fleet with `gcs run ... --attach --clock wall --speedup K`. State (pids, logs, each
# vehicle's parameters and telemetry logs) lives in $FLEET_DIR (default: .fleet in the current
# directory); parameters persist there across restarts.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/bootstrap.sh"
FLEET_DIR="${FLEET_DIR:-$PWD/.fleet}"
PIDS="$FLEET_DIR/pids"

usage() { sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }

stop_fleet() {
  if [ ! -f "$PIDS" ]; then echo "launch_fleet: no fleet running (no $PIDS)"; return 0; fi
  while read -r pid name; do
    if kill -0 "$pid" 2>/dev/null; then
      kill "$pid"
      for _ in $(seq 1 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      if kill -0 "$pid" 2>/dev/null; then kill -9 "$pid"; fi
      echo "stopped $name (pid $pid)"
    fi
  done < "$PIDS"
  rm -f "$PIDS"
}

mission="" count="" vehicle="quad" plane_model="low_order" dialect="px4" speedup="1" base="14540" qgc="" clock="" signing=()
while [ $# -gt 0 ]; do
  case "$1" in
    --stop) stop_fleet; exit 0 ;;
    -h|--help) usage 0 ;;
    -n) count="${2:?-n needs a number}"; shift 2 ;;
    --vehicle) vehicle="${2:?--vehicle needs quad or plane}"; shift 2 ;;
    --plane-model) plane_model="${2:?--plane-model needs low_order or 6dof}"; shift 2 ;;
    --dialect) dialect="${2:?--dialect needs px4 or ardupilot}"; shift 2 ;;
    --speedup) speedup="${2:?--speedup needs a number}"; shift 2 ;;
    --clock) clock="${2:?--clock needs lockstep or wall}"; shift 2 ;;
    --base-port) base="${2:?--base-port needs a port}"; shift 2 ;;
    --qgc) qgc="--qgc"; shift ;;
    --signing-key-file) signing=(--signing-key-file "$(realpath "${2:?--signing-key-file needs a file}")"); shift 2 ;;
    -*) echo "launch_fleet: unknown option $1" >&2; usage 2 ;;
    *) mission="$1"; shift ;;
  esac
done
if [ -n "$mission" ] && [ -n "$count" ]; then echo "launch_fleet: give a mission file or -n N, not both" >&2; exit 2; fi
if [ -z "$mission" ] && [ -z "$count" ]; then usage 2; fi
if [ -f "$PIDS" ]; then echo "launch_fleet: a fleet is already running ($PIDS); stop it with --stop" >&2; exit 2; fi
if [ -z "$clock" ]; then if [ -n "$mission" ]; then clock="lockstep"; else clock="wall"; fi; fi
case "$clock" in lockstep|wall) ;; *) echo "launch_fleet: --clock must be lockstep or wall, got '$clock'" >&2; exit 2 ;; esac

# One command line per vehicle: from the mission (the same mapping `gcs run` uses), or N vehicles
# 5 m apart eastward from PX4 SITL's default home.
if [ -n "$mission" ]; then
  commands="$("$PY" -m gcs fleet-commands "$mission" --clock "$clock" --speedup "$speedup" --base-port "$base" \
    $qgc --state-root "$FLEET_DIR" "${signing[@]}")" || exit 2
  names="$("$PY" -c 'import sys; from gcs.mission.loader import load_mission; print("\n".join(load_mission(sys.argv[1]).vehicle_ids))' "$mission")"
else
  case "$count" in ''|*[!0-9]*) echo "launch_fleet: -n needs a positive number" >&2; exit 2 ;; esac
  commands="$("$PY" - "$count" "$vehicle" "$speedup" "$base" "$qgc" "$dialect" "$FLEET_DIR" "$clock" "$plane_model" "${signing[@]}" <<'PYEOF'
import shlex, sys
from vehicles.frames import GeoPoint, ned_to_geodetic
n, vehicle, speedup, base, qgc = int(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
dialect, state_root, clock, plane_model = sys.argv[6], sys.argv[7], sys.argv[8], sys.argv[9]
home0 = GeoPoint(47.397742, 8.545594, 488.0)
for k in range(n):
    h = ned_to_geodetic([0.0, 5.0 * k, 0.0], home0)
    argv = [sys.executable, "-m", "sitl", "--vehicle", vehicle, "--sysid", str(k + 1), "--speedup", speedup,
            f"--home={h.lat_deg:.9f},{h.lon_deg:.9f},{h.alt_m:.3f}", "--out", f"127.0.0.1:{base + k}",
            "--dialect", dialect, "--state-dir", f"{state_root}/vehicle{k + 1}"]
    if vehicle == "plane":
        argv += ["--plane-model", plane_model]
    if clock == "lockstep":
        argv += ["--lockstep"]
    if qgc:
        argv += ["--out", "127.0.0.1:14550"]
    argv += sys.argv[10:]  # --signing-key-file FILE
    print(shlex.join(argv))
PYEOF
)"
  names="$(seq 1 "$count" | sed 's/^/vehicle/')"
fi

mkdir -p "$FLEET_DIR"
: > "$PIDS"
k=0
paste -d '\t' <(echo "$names") <(echo "$commands") | while IFS=$'\t' read -r name cmd; do
  log="$FLEET_DIR/$name.log"
  # exec: the background job becomes the vehicle itself, so $! is the vehicle's pid.
  eval "exec nohup $cmd" > "$log" 2>&1 &
  pid=$!
  echo "$pid $name" >> "$PIDS"
  echo "$name: sysid $((k + 1)) pid $pid -> udp 127.0.0.1:$((base + k))${qgc:+ and 127.0.0.1:14550}  (log $log)"
  k=$((k + 1))
done
# Wait until every vehicle has started (it prints "sitl: sysid ...") or has died.
dead=0
while read -r pid name; do
  for _ in $(seq 1 100); do
    grep -q "^sitl: sysid" "$FLEET_DIR/$name.log" 2>/dev/null && break
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.2
  done
  if ! kill -0 "$pid" 2>/dev/null; then echo "launch_fleet: $name exited at once; its log:" >&2; cat "$FLEET_DIR/$name.log" >&2; dead=1; fi
done < "$PIDS"
if [ "$dead" = 1 ]; then stop_fleet >/dev/null; exit 1; fi
if [ "$clock" = lockstep ]; then
  echo "fleet running in lockstep: simulated time stands still until a GCS attaches (gcs run MISSION --attach)"
fi
echo "fleet running; stop it with: scripts/launch_fleet.sh --stop"
