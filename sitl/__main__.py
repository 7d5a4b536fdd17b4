"""python -m sitl: run one simulated vehicle until killed."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import signal
import sys
import time
from pathlib import Path

from mavproto.lockstep import LOCKSTEP_PORT_OFFSET, master_port_for
from mavproto.signing import load_key_file
from sitl.autopilot.params import ParamError
from sitl.autopilot.plane_airframe import PLANE_MODELS
from sitl.mavlink.link import parse_endpoint
from sitl.run_loop import run_vehicles
from sitl.vehicle_process import PX4_DEFAULT_HOME, VehicleConfig, VehicleProcess
from vehicles import native
from vehicles.control.registry import CONTROLLERS
from vehicles.environment import DiscreteGust, GpsSpec, parse_gust
from vehicles.frames import GeoPoint, ned_to_geodetic
from vehicles.quad_airframes import AirframeError, available_quad_airframes
from vehicles.sensors import BaroSpec, SensorSpec

COUNT_SPACING_M = 5.0  # --count: each next vehicle this far east (as scripts/launch_fleet.sh -n)


def _floats(text: str, count: int, what: str) -> tuple[float, ...]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: {text!r} is not {count} comma-separated numbers") from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{what}: {text!r} must be {count} finite comma-separated numbers")
    return values


def _endpoint(text: str) -> tuple[str, int]:
    try:
        return parse_endpoint(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        return name, float(value) if sep else math.nan
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param {text!r} must be NAME=NUMBER") from None


def _turbulence(text: str) -> float | str:
    if text in ("light", "moderate", "severe"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--turbulence: {text!r} is neither light/moderate/severe nor a wind speed in m/s"
        ) from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"--turbulence: {text!r} must be a wind speed >= 0 m/s")
    return value


def _gust(text: str) -> DiscreteGust:
    try:
        return parse_gust(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"--gust: {err}") from None


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="sitl", description="One simulated vehicle speaking MAVLink 2 over UDP."
    )
    ap.add_argument("--vehicle", choices=["quad", "plane"], default="quad")
    ap.add_argument("--sysid", type=int, help="MAVLink system id, 1..250 (required, except with --fleet)")
    ap.add_argument(
        "--controller",
        choices=list(CONTROLLERS),
        default="pid",
        help="a multicopter's onboard controller: "
        + "; ".join(f"{name}: {desc}" for name, (_, _, desc) in CONTROLLERS.items()),
    )
    ap.add_argument(
        "--airframe",
        default="hummingbird",
        help="a multicopter's airframe data: one of "
        + ", ".join(available_quad_airframes())
        + " (vehicles/airframes/) or the path of your own YAML file in the same format",
    )
    ap.add_argument(
        "--plane-model",
        choices=list(PLANE_MODELS),
        default="low_order",
        help="a plane's model: low_order (Zhao 2012 ch. 3 speed/heading autopilot, a 2 kg trainer at "
        "10/15/20 m/s, runway takeoff) or 6dof (Aerosonde rigid body with NDI loops, Zhu 2017: "
        "22/39/47 m/s, launcher takeoff, belly landing)",
    )
    ap.add_argument(
        "--airborne",
        type=float,
        metavar="ALT_M",
        help="a plane boots in flight ALT_M above home, straight and level at its cruise airspeed on "
        "--yaw-deg, armed, in POSCTL (ArduPlane: CRUISE): flying on, course and altitude held",
    )
    ap.add_argument(
        "--dialect",
        choices=["px4", "ardupilot"],
        default="px4",
        help="impersonate PX4 (autopilot 12) or ArduCopter/ArduPlane (autopilot 3)",
    )
    ap.add_argument(
        "--state-dir",
        type=Path,
        help="where parameters persist (params.parm) and telemetry logs go (*.tlog); "
        "default sitl-state/DIALECT-VEHICLE-SYSID in the current directory",
    )
    ap.add_argument(
        "--signing-key-file",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing: sign everything sent, refuse unsigned frames (RADIO_STATUS aside), bad "
        "signatures and replays. FILE holds one line: 64 hex digits (the 32-byte key) or a passphrase "
        "(key = its SHA-256, as MAVProxy's `signing setup PASSPHRASE`). The key and timestamps persist "
        "in the state dir (signing.json)",
    )
    ap.add_argument(
        "--signing-setup",
        action="store_true",
        help="accept SETUP_SIGNING while signing is off (this link is trusted); with signing on only "
        "a SETUP_SIGNING signed with the current key is accepted",
    )
    ap.add_argument(
        "--ephemeral", action="store_true", help="keep no parameter file and write no telemetry log"
    )
    ap.add_argument(
        "--speedup",
        type=float,
        default=1.0,
        help="simulated seconds per wall second (lockstep: only if the master vanishes and did not say)",
    )
    ap.add_argument(
        "--lockstep",
        nargs="?",
        const="auto",
        metavar="HOST:PORT",
        help="advance simulated time only as the clock master (the ground station) grants it; the master "
        f"listens on HOST:PORT (default: the first --out host, its port + {LOCKSTEP_PORT_OFFSET})",
    )
    ap.add_argument(
        "--home", type=lambda s: _floats(s, 3, "--home"), help="LAT,LON,ALT of home (deg, deg, m AMSL)"
    )
    ap.add_argument(
        "--out",
        type=_endpoint,
        action="append",
        default=[],
        help="HOST:PORT to stream to (repeatable); default 127.0.0.1:14540+sysid-1",
    )
    ap.add_argument(
        "--bind", type=_endpoint, default=("127.0.0.1", 0), help="local HOST:PORT (default: any free port)"
    )
    ap.add_argument("--yaw-deg", type=float, default=0.0, help="initial heading")
    ap.add_argument(
        "--wind-ned",
        type=lambda s: _floats(s, 3, "--wind-ned"),
        default=(0.0, 0.0, 0.0),
        help="steady wind N,E,D in m/s (where the air goes)",
    )
    ap.add_argument(
        "--gps-noise",
        type=lambda s: _floats(s, 3, "--gps-noise"),
        default=(0.0, 0.0, 0.0),
        help="GPS 1-sigma noise: HORIZONTAL_M,VERTICAL_M,VELOCITY_MPS",
    )
    ap.add_argument("--gps-rate", type=float, default=5.0, help="GPS fixes per second")
    ap.add_argument(
        "--turbulence",
        type=_turbulence,
        help="Dryden turbulence (MIL-F-8785C low altitude): the wind speed at 20 ft in m/s, "
        "or light / moderate / severe (15 / 30 / 45 kt)",
    )
    ap.add_argument(
        "--gust",
        type=_gust,
        action="append",
        default=[],
        help="1-cosine gust START_S,DURATION_S,N,E,D[,PERIOD_S]: peak N,E,D m/s (repeatable)",
    )
    ap.add_argument(
        "--sensor-noise",
        choices=["none", "typical"],
        default="none",
        help="IMU, barometer and attitude-estimate noise: none (ideal, the default) or typical "
        "(an ICM-20602-class IMU, a barometer with 0.2 m noise and 1 m drift, a 0.4 deg AHRS)",
    )
    ap.add_argument(
        "--baro-noise",
        type=lambda s: _floats(s, 2, "--baro-noise"),
        help="SIGMA_M,DRIFT_SIGMA_M of the barometer (adds one to --sensor-noise none)",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of every random process")
    ap.add_argument(
        "--param", type=_param, action="append", default=[], help="NAME=VALUE initial parameter (repeatable)"
    )
    ap.add_argument(
        "--count",
        type=int,
        default=1,
        help=f"run N vehicles in this process (as sim_vehicle.py --count): sysid, ports + k, home "
        f"{COUNT_SPACING_M:g} m further east each",
    )
    ap.add_argument(
        "--fleet",
        type=Path,
        help="run the vehicles of a JSON file in this process: a list of command lines, one per vehicle",
    )
    ap.add_argument("--label", help="ignored: what `ps` shows of a --fleet process (its vehicles' ports)")
    return ap


def _sensors(args) -> SensorSpec:
    spec = SensorSpec.preset(args.sensor_noise)
    if args.baro_noise is not None:
        spec = dataclasses.replace(spec, baro=BaroSpec(*args.baro_noise))
    return spec


def config_from_args(args) -> VehicleConfig:
    """The vehicle a parsed command line describes; ValueError names what is wrong."""
    if args.sysid is None:
        raise ValueError("--sysid is required (1..250)")
    if not 1 <= args.sysid <= 250:
        raise ValueError(f"--sysid must be 1..250, got {args.sysid}")
    if not args.speedup > 0 or not math.isfinite(args.speedup):
        raise ValueError(f"--speedup must be a positive number, got {args.speedup}")
    if any(v < 0 for v in args.gps_noise) or not args.gps_rate > 0:
        raise ValueError("--gps-noise sigmas must be >= 0 and --gps-rate > 0")
    home = GeoPoint(*args.home) if args.home else PX4_DEFAULT_HOME
    if not (-90 <= home.lat_deg <= 90 and -180 <= home.lon_deg <= 180):
        raise ValueError(f"--home latitude/longitude out of range: {home}")
    outputs = args.out or [("127.0.0.1", 14540 + args.sysid - 1)]
    lockstep_master = None
    if args.lockstep == "auto":
        lockstep_master = (outputs[0][0], master_port_for(outputs[0][1]))
    elif args.lockstep is not None:
        try:
            lockstep_master = parse_endpoint(args.lockstep)
        except ValueError as err:
            raise ValueError(f"--lockstep: {err}") from None
    if args.airborne is not None:
        if args.vehicle != "plane":
            raise ValueError("--airborne is for planes (--vehicle plane): a quad boots on the ground")
        if not (math.isfinite(args.airborne) and args.airborne > 0):
            raise ValueError(f"--airborne must be an altitude above home > 0 m, got {args.airborne}")
    try:
        sensors = _sensors(args)
    except ValueError as err:
        raise ValueError(f"--baro-noise: {err}") from None
    cfg = VehicleConfig(
        sysid=args.sysid,
        speedup=args.speedup,
        home=home,
        outputs=outputs,
        bind=args.bind,
        yaw_rad=math.radians(args.yaw_deg),
        wind_ned_mps=args.wind_ned,
        gps=GpsSpec(*args.gps_noise, rate_hz=args.gps_rate),
        seed=args.seed,
        param_overrides=dict(args.param),
        vehicle=args.vehicle,
        dialect=args.dialect,
        controller=args.controller,
        airframe=args.airframe,
        plane_model=args.plane_model,
        airborne_alt_m=args.airborne,
        turbulence=args.turbulence,
        gusts=tuple(args.gust),
        sensors=sensors,
        lockstep_master=lockstep_master,
        signing_key=None if args.signing_key_file is None else load_key_file(args.signing_key_file),
        signing_setup=args.signing_setup,
    )
    if not args.ephemeral:
        state = args.state_dir or Path("sitl-state") / f"{args.dialect}-{args.vehicle}-{args.sysid}"
        cfg.param_file = state / "params.parm"
        cfg.signing_state = state / "signing.json"
        cfg.tlog = state / time.strftime("flight-%Y%m%d-%H%M%S.tlog", time.gmtime())
    return cfg


def counted_configs(cfg: VehicleConfig, count: int, explicit_state_dir: bool) -> list[VehicleConfig]:
    """--count N, as ArduPilot's sim_vehicle.py --count: vehicle k has sysid + k, every port + k
    (its outputs and its lockstep master's), a home COUNT_SPACING_M further east, its own state."""
    out = []
    for k in range(count):
        home = ned_to_geodetic([0.0, COUNT_SPACING_M * k, 0.0], cfg.home)
        c = dataclasses.replace(
            cfg,
            sysid=cfg.sysid + k,
            home=home,
            outputs=[(h, p + k) for h, p in cfg.outputs],
            lockstep_master=None
            if cfg.lockstep_master is None
            else (cfg.lockstep_master[0], cfg.lockstep_master[1] + k),
        )
        if cfg.param_file is not None:
            state = cfg.param_file.parent
            state = (
                state / f"vehicle{k + 1}"
                if explicit_state_dir
                else state.with_name(f"{state.name.rsplit('-', 1)[0]}-{cfg.sysid + k}")
            )
            c.param_file = state / "params.parm"
            c.signing_state = state / "signing.json"
            c.tlog = state / cfg.tlog.name
        out.append(c)
    return out


def fleet_configs(path: Path) -> list[VehicleConfig]:
    """--fleet FILE: a JSON list of command lines (without `python -m sitl`), one per vehicle,
    each read exactly as a command line of its own (gcs/launcher.py writes these)."""
    try:
        lines = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"--fleet {path}: {err}") from None
    if not isinstance(lines, list) or not lines or not all(isinstance(x, list) for x in lines):
        raise ValueError(f"--fleet {path}: expected a non-empty JSON list of argument lists")
    parser = build_parser()
    configs = []
    for k, argv in enumerate(lines):
        try:
            configs.append(config_from_args(parser.parse_args([str(a) for a in argv])))
        except ValueError as err:
            raise ValueError(f"--fleet {path}: vehicle {k}: {err}") from None
        except SystemExit:
            raise ValueError(f"--fleet {path}: vehicle {k}: invalid arguments {argv}") from None
    sysids = [c.sysid for c in configs]
    if len(set(sysids)) != len(sysids):
        raise ValueError(f"--fleet {path}: sysids repeat: {sysids}")
    return configs


def describe(cfg: VehicleConfig, proc: VehicleProcess) -> str:
    host, port = proc.link.local_address
    outs = ", ".join(f"{h}:{p}" for h, p in cfg.outputs)
    kind = f" {cfg.airframe} controller {cfg.controller}" if cfg.vehicle == "quad" else f" {cfg.plane_model}"
    if cfg.airborne_alt_m is not None:
        kind += f" airborne at {cfg.airborne_alt_m:g} m"
    clock = (
        f" lockstep (master {cfg.lockstep_master[0]}:{cfg.lockstep_master[1]})"
        if cfg.lockstep_master
        else f" speedup {cfg.speedup:g}"
    )
    state = f", state in {cfg.param_file.parent}" if cfg.param_file else ""
    return (
        f"sitl: sysid {cfg.sysid} {cfg.vehicle} {cfg.dialect}{kind}{clock} on {host}:{port} -> {outs}{state}"
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.fleet is not None:
            configs = fleet_configs(args.fleet)
        else:
            cfg = config_from_args(args)
            if not 1 <= args.count <= 250 or cfg.sysid + args.count - 1 > 250:
                raise ValueError(f"--count must keep sysids within 1..250, got {args.count} from {cfg.sysid}")
            configs = (
                counted_configs(cfg, args.count, args.state_dir is not None) if args.count > 1 else [cfg]
            )
    except ValueError as err:
        print(f"sitl: {err}", file=sys.stderr)
        return 2
    procs = []
    for cfg in configs:
        try:
            procs.append(VehicleProcess(cfg))
        except (ParamError, AirframeError, OSError) as err:
            what = {ParamError: "--param", AirframeError: "--airframe"}.get(
                type(err), f"cannot bind {cfg.bind[0]}:{cfg.bind[1]}"
            )
            print(f"sitl: sysid {cfg.sysid}: {what}: {err}", file=sys.stderr)
            for p in procs:
                p.close()
            return 2

    def stop(*_):
        for p in procs:
            p.stop()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    for cfg, proc in zip(configs, procs):
        print(describe(cfg, proc), file=sys.stderr, flush=True)
    print(f"sitl: native vehicle code {native.status()[1]}", file=sys.stderr, flush=True)
    run_vehicles(procs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
