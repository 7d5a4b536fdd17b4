"""Starting and stopping the SITL vehicle processes a mission names.

`sitl_argv` is the single mapping from a mission vehicle to a `python -m sitl` command line;
`gcs run` and `scripts/launch_fleet.sh` both use it, so a fleet launched by hand (then flown
with `gcs run --attach`) is the same fleet `gcs run` would start.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from gcs.mission.schema import Mission
from gcs.mission.vehicle_config import gps_spec, sensor_spec
from mavproto.lockstep import master_port_for
from vehicles.frames import ned_to_geodetic

DEFAULT_BASE_PORT = 14540  # PX4 SITL's API port of instance 0
QGC_PORT = 14550
SHARED_ABOVE = 16  # larger fleets share processes (process_groups)


def sitl_argv(
    mission: Mission,
    index: int,
    base_port: int,
    speedup: float | None,
    gcs_link: bool = False,
    state_dir: Path | None = None,
    lockstep: bool = False,
    signing_key_file: Path | None = None,
) -> list[str]:
    """`lockstep`: the vehicle waits for its clock master (the GCS) at the port 1000 above its
    API port; `speedup` is then only what it goes on at if the master vanishes (None: 1x).
    `signing_key_file`: the vehicle signs with the key in it (the path goes on the command line,
    never the key)."""
    v = mission.vehicles[index]
    home = ned_to_geodetic(v.spawn_ned_m, mission.origin.geo_point())
    argv = [
        sys.executable,
        "-m",
        "sitl",
        "--vehicle",
        v.type,
        "--sysid",
        str(index + 1),
        "--dialect",
        v.dialect,
        "--controller",
        v.controller,
        "--airframe",
        v.airframe,
        "--speedup",
        f"{speedup or 1.0:g}",
        # NAME=VALUE: a value may start with '-', which argparse would take for an option.
        f"--home={home.lat_deg:.9f},{home.lon_deg:.9f},{home.alt_m:.3f}",
        f"--yaw-deg={math.degrees(v.spawn_yaw_rad):.4f}",
        "--out",
        f"127.0.0.1:{base_port + index}",
        "--seed",
        str(mission.seed),
    ]
    if v.type == "plane":
        argv += ["--plane-model", v.plane_model_name]
        if mission.plane_start == "airborne":  # in flight at the take-off altitude (gcs/sim/plane.py)
            argv += ["--airborne", f"{mission.takeoff_alt_m:g}"]
    if lockstep:
        argv += ["--lockstep", f"127.0.0.1:{master_port_for(base_port + index)}"]
    if gcs_link:
        argv += ["--out", f"127.0.0.1:{QGC_PORT}"]
    # Parameters and tlog in the run's own directory: every run starts from the defaults (the
    # mission file says what to change) and keeps its logs.
    argv += ["--state-dir", str(state_dir)] if state_dir is not None else ["--ephemeral"]
    if signing_key_file is not None:
        argv += ["--signing-key-file", str(Path(signing_key_file).resolve())]
    wind = mission.environment.wind_ned_mps
    if any(wind):
        argv += ["--wind-ned=" + ",".join(f"{w:g}" for w in wind)]
    env = mission.environment
    if env.turbulence is not None:
        argv += [
            "--turbulence",
            f"{env.turbulence:g}" if isinstance(env.turbulence, float) else env.turbulence,
        ]
    for g in env.gusts:
        values = (g.start_s, g.duration_s, *g.peak_ned_mps) + (() if g.period_s is None else (g.period_s,))
        argv += ["--gust=" + ",".join(f"{x:g}" for x in values)]
    noise = env.sensor_noise
    if noise is not None:
        argv += ["--sensor-noise", noise.preset]
        if noise.baro_sigma_m is not None or noise.baro_drift_sigma_m is not None:
            baro = sensor_spec(mission).baro  # the preset's barometer with the mission's overrides
            assert baro is not None, "a mission's barometer overrides make a barometer"
            argv += [f"--baro-noise={baro.noise_sigma_m:g},{baro.drift_sigma_m:g}"]
    gps = gps_spec(mission)
    if not gps.noiseless:
        argv += [
            "--gps-noise",
            f"{gps.horizontal_sigma_m:g},{gps.vertical_sigma_m:g},{gps.velocity_sigma_mps:g}",
        ]
        argv += ["--gps-rate", f"{gps.rate_hz:g}"]
    return argv


@dataclass
class FleetProcesses:
    processes: list[subprocess.Popen]
    log_paths: list[Path]  # one per process
    groups: list[list[int]]  # the vehicles (mission indices) each process runs

    def poll_dead(self) -> list[tuple[int, int]]:
        """(vehicle index, exit code) of every vehicle whose process has exited."""
        return [
            (k, p.returncode)
            for p, group in zip(self.processes, self.groups)
            if p.poll() is not None
            for k in group
        ]

    def log_tail(self, index: int, lines: int = 5) -> str:
        """The last lines of the log of the process that runs vehicle `index`."""
        path = next(log for log, group in zip(self.log_paths, self.groups) if index in group)
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""
        return " | ".join(text.strip().splitlines()[-lines:])

    def stop(self, timeout_s: float = 5.0) -> None:
        for p in self.processes:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.processes:
            try:
                p.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def process_groups(count: int, per_process: int | None) -> list[list[int]]:
    """Which vehicles share a process. None: one process per vehicle up to SHARED_ABOVE vehicles
    (a vehicle's crash takes only itself down), beyond that as many processes as CPU cores, which
    costs less than one process per vehicle (fewer wake-ups, one interpreter's code in the cache)."""
    if per_process is None:
        cores = os.cpu_count() or 1
        per_process = 1 if count <= SHARED_ABOVE else -(-count // cores)
    return [list(range(k, min(k + per_process, count))) for k in range(0, count, per_process)]


def _die_with_parent() -> None:
    """In the child, before exec: ask Linux to SIGTERM it when the GCS that started it dies, so a
    killed ground station never leaves vehicles flying behind it (no-op elsewhere)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def start_fleet(
    mission: Mission,
    base_port: int,
    speedup: float | None,
    log_dir: Path,
    gcs_link: bool = False,
    lockstep: bool = False,
    per_process: int | None = 1,
    signing_key_file: Path | None = None,
) -> FleetProcesses:
    """Start the mission's vehicles: `per_process` vehicles in each `python -m sitl` process
    (None: process_groups decides). Logs: <id>.log per process of one vehicle, else
    <first id>..<last id>.log, with the command lines in <same>.json (`python -m sitl --fleet`)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    procs, logs = [], []
    groups = process_groups(len(mission.vehicles), per_process)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    try:
        for group in groups:
            argvs = [
                sitl_argv(
                    mission,
                    k,
                    base_port,
                    speedup,
                    gcs_link,
                    log_dir / mission.vehicles[k].id,
                    lockstep,
                    signing_key_file,
                )
                for k in group
            ]
            if len(group) == 1:
                name, argv = mission.vehicles[group[0]].id, argvs[0]
            else:
                name = f"{mission.vehicles[group[0]].id}..{mission.vehicles[group[-1]].id}"
                fleet_file = log_dir / f"{name}.json"
                fleet_file.write_text(json.dumps([a[3:] for a in argvs], indent=1) + "\n")
                # The ports stay on the command line, so `ps` (and the tests' leak check) sees them.
                outs = [a[a.index("--out") + 1] for a in argvs]
                argv = [sys.executable, "-m", "sitl", "--fleet", str(fleet_file), "--label", ",".join(outs)]
            log_path = log_dir / f"{name}.log"
            with open(log_path, "w", encoding="utf-8") as log:
                procs.append(
                    subprocess.Popen(
                        argv,
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        stdin=subprocess.DEVNULL,
                        env=env,
                        preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
                        # Its own session: a Ctrl-C in the terminal reaches the GCS only, which
                        # lands the fleet and then stops it (the vehicles die with the GCS anyway).
                        start_new_session=True,
                    )
                )
            logs.append(log_path)
    except BaseException:
        FleetProcesses(procs, logs, groups[: len(procs)]).stop()
        raise
    return FleetProcesses(procs, logs, groups)
