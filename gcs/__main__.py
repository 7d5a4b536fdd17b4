"""python -m gcs: run a mission, validate a mission file, print the schema or the fleet's commands, sweep.

Exit codes of `run`: 0 the mission flew and every success criterion held; 1 it flew but a
criterion failed; 2 the run failed (bad file, refused command, lost vehicle, ...).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import shlex
import sys
import time
from pathlib import Path

from gcs.launcher import DEFAULT_BASE_PORT, sitl_argv
from gcs.mission.cli import schema_main, validate_main
from gcs.mission.loader import MissionError, load_mission
from gcs.report import write_report
from gcs.run_state import ResumeRefused, load_resume_point, newest_run_dir
from mavproto.signing import load_key_file


def _per_process(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give a whole number >= 1 or 'auto'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give a whole number >= 1 or 'auto'")
    return value


_CLOCK_DEFAULT = object()  # --speedup not given: the clock's (and the dashboard's) default


def _speedup(text: str) -> float | None:
    """A speed-up: a number > 0, or "max" (None: uncapped, lockstep only)."""
    if text == "max":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give a number > 0 or 'max'") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{text!r}: give a number > 0 or 'max'")
    return value


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="gcs", description="Ground station that flies SITL fleets in formation."
    )
    sub = ap.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="fly a mission: launch (or attach to) the fleet, fly, land, report")
    _add_fleet_arguments(run)
    run.add_argument("--headless", action="store_true", help="no dashboard")
    run.add_argument("--report", help="write the JSON report here")
    run.add_argument(
        "--report-html",
        metavar="FILE",
        help="also write the run's HTML report here (report.html in the run directory is always written)",
    )
    run.add_argument(
        "--attach", action="store_true", help="fly vehicles already running (scripts/launch_fleet.sh)"
    )
    run.add_argument(
        "--resume",
        nargs="?",
        const="",
        metavar="RUN_DIR",
        help="with --attach: continue the interrupted run whose --log-dir is RUN_DIR (default: the newest "
        "runs/<mission>-*) at the mission time it had reached, taking the airborne fleet over without "
        "arming or taking off",
    )
    run.add_argument(
        "--dashboard-port", type=int, default=8080, help="dashboard HTTP port (next free one if taken)"
    )
    run.add_argument(
        "--dashboard-host",
        default="127.0.0.1",
        help="address the dashboard listens on (default 127.0.0.1; beyond loopback a token is required)",
    )
    run.add_argument(
        "--dashboard-token",
        help="token the dashboard's URL must carry (default: a random one beyond loopback, none on loopback)",
    )
    run.add_argument("--log-dir", help="where vehicle logs go (default runs/<mission>-<time>)")
    run.add_argument(
        "--operator", action="store_true", help="wait for the dashboard's Arm / Take off / Start buttons"
    )
    run.add_argument(
        "--keep-dashboard", action="store_true", help="keep serving the dashboard after the run, until Ctrl-C"
    )
    run.add_argument(
        "--vehicles-per-process",
        type=_per_process,
        default=None,
        metavar="K|auto",
        help="vehicles each launched `python -m sitl` process runs (default auto: one each up to 16 "
        "vehicles, else as many processes as CPU cores)",
    )

    val = sub.add_parser("validate", help="check a mission file and print every problem with its field path")
    val.add_argument("mission")

    sub.add_parser("schema", help="print the mission file JSON Schema (for editors)")

    from gcs.sweep.cli import add_parser as add_sweep_parser

    add_sweep_parser(sub)

    rep = sub.add_parser("report", help="draw a finished run's report.html again from its run directory")
    rep.add_argument("run_dir", metavar="RUN_DIR")
    rep.add_argument("--out", metavar="FILE", help="write it here instead of RUN_DIR/report.html")

    play = sub.add_parser(
        "replay", help="serve a finished run's dashboard again from its logs (no vehicle is started)"
    )
    play.add_argument("run_dir", metavar="RUN_DIR", help="the run's --log-dir (runs/<mission>-<time>)")
    play.add_argument("--port", type=int, default=8080, help="dashboard HTTP port (next free one if taken)")
    play.add_argument(
        "--dashboard-host",
        default="127.0.0.1",
        help="address to listen on (beyond loopback a token is required)",
    )
    play.add_argument("--dashboard-token", help="token the URL must carry (default: random beyond loopback)")
    play.add_argument("--speed", type=_speedup, default=1.0, help="playback speed-up (default 1)")
    play.add_argument("--paused", action="store_true", help="start paused at the beginning")

    cmds = sub.add_parser(
        "fleet-commands", help="print the `python -m sitl` command line of every vehicle of a mission"
    )
    _add_fleet_arguments(cmds)
    cmds.add_argument(
        "--state-root",
        type=Path,
        help="each vehicle keeps its parameters and telemetry log in STATE_ROOT/<vehicle id> "
        "(default: none kept)",
    )
    return ap


def _add_fleet_arguments(parser: argparse.ArgumentParser) -> None:
    """What `run` and `fleet-commands` share: the fleet they start must be the same one."""
    parser.add_argument("mission", help="mission YAML file")
    parser.add_argument(
        "--clock",
        choices=["lockstep", "wall"],
        default="lockstep",
        help="lockstep (default): the GCS grants the fleet its simulated time, so the outcome depends "
        "only on mission and seed; wall: everyone paces itself by the wall clock at --speedup (for "
        "tools that cannot take part: MAVSDK scripts, QGroundControl, MAVProxy)",
    )
    parser.add_argument(
        "--speedup",
        type=_speedup,
        default=_CLOCK_DEFAULT,
        metavar="K|max",
        help="lockstep: at most K simulated seconds per wall second, 'max' uncapped (default: max with "
        "--headless, 1 with the dashboard); wall: exactly K (default 1)",
    )
    parser.add_argument(
        "--base-port", type=int, default=DEFAULT_BASE_PORT, help="UDP port of vehicle 0 (vehicle k: +k)"
    )
    parser.add_argument(
        "--qgc", action="store_true", help="vehicles also stream to UDP 14550 for QGroundControl"
    )
    parser.add_argument(
        "--signing-key-file",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing: sign everything sent, refuse unsigned or replayed frames, and start the "
        "vehicles with the same key. FILE: one line, 64 hex digits or a passphrase (SHA-256, as MAVProxy)",
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "validate":
        return validate_main(args.mission)
    if args.command == "schema":
        return schema_main()
    if args.command == "sweep":
        from gcs.sweep.cli import sweep_main

        return sweep_main(args)
    if args.command == "report":
        from gcs.report_html import report_main

        return report_main(args.run_dir, args.out)
    if args.command == "replay":
        from gcs.replay import replay_main

        if args.speed is None:
            print("gcs replay: --speed takes a number > 0", file=sys.stderr)
            return 2
        return replay_main(
            args.run_dir, args.port, args.dashboard_host, args.dashboard_token, args.speed, args.paused
        )
    try:
        mission = load_mission(args.mission)
    except MissionError as err:
        for problem in err.problems:
            print(f"{args.mission}: {problem}", file=sys.stderr)
        print(f"{args.mission}: {len(err.problems)} problem(s); nothing flies", file=sys.stderr)
        return 2
    try:
        speedup = _resolve_speedup(args)
        if args.signing_key_file is not None:
            load_key_file(args.signing_key_file)  # a bad file is named before anything starts
    except ValueError as err:
        print(f"gcs: {err}", file=sys.stderr)
        return 2
    if args.command == "fleet-commands":
        for k in range(len(mission.vehicles)):
            state = args.state_root / mission.vehicles[k].id if args.state_root else None
            argv = sitl_argv(
                mission,
                k,
                args.base_port,
                speedup,
                args.qgc,
                state,
                args.clock == "lockstep",
                signing_key_file=args.signing_key_file,
            )
            print(shlex.join(argv))
        return 0
    return _run(mission, args, speedup)


def _resolve_speedup(args) -> float | None:
    """The speed-up the user asked for, or the default of the clock (and of the dashboard)."""
    if args.speedup is _CLOCK_DEFAULT:
        if args.clock == "wall":
            return 1.0
        watching = args.command == "run" and not args.headless
        return 1.0 if watching else None
    if args.speedup is None and args.clock == "wall":
        raise ValueError("--speedup max needs --clock lockstep; the wall clock takes a number > 0")
    return args.speedup


def _run(mission, args, speedup: float | None) -> int:
    from gcs.runner import MissionRunner, RunOptions

    stamp = time.strftime("%Y%m%d-%H%M%S")
    try:
        resume = _resume_point(mission, args)
    except ResumeRefused as err:
        print(f"gcs: cannot resume: {err}", file=sys.stderr)
        return 2
    log_dir = Path(args.log_dir) if args.log_dir else Path("runs") / f"{mission.name}-{stamp}"
    options = RunOptions(
        speedup=speedup,
        clock=args.clock,
        base_port=args.base_port,
        attach=args.attach,
        log_dir=log_dir if resume is None else resume.run_dir,
        gcs_link=args.qgc,
        operator=args.operator,
        vehicles_per_process=args.vehicles_per_process,
        signing_key_file=args.signing_key_file,
        resume=resume,
    )
    if args.operator and args.headless:
        print("gcs: --operator needs the dashboard (drop --headless)", file=sys.stderr)
        return 2
    if args.dashboard_token is not None:
        from gcs.web.access import check_token

        if (problem := check_token(args.dashboard_token)) is not None:
            print(f"gcs: {problem}", file=sys.stderr)
            return 2

    runner = MissionRunner(mission, options)

    async def go() -> dict:
        dashboard = None
        progress = None
        if args.headless:
            from gcs.progress import show_progress

            progress = asyncio.ensure_future(show_progress(runner))
        if not args.headless:
            from gcs.web.dashboard import Dashboard

            dashboard = Dashboard(
                runner, port=args.dashboard_port, host=args.dashboard_host, token=args.dashboard_token
            )
            print(f"gcs: dashboard at {dashboard.url}", flush=True)
        try:
            report = await runner.run()
            if dashboard is not None and args.keep_dashboard:
                print(f"gcs: run finished; dashboard still at {dashboard.url} (Ctrl-C to quit)", flush=True)
                await asyncio.Event().wait()
            return report
        finally:
            if progress is not None:
                progress.cancel()
            if dashboard is not None:
                dashboard.stop()

    try:
        report = asyncio.run(go())
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 2
    if args.report:
        write_report(args.report, report)
    _write_html(args, mission, runner, report)
    _print_summary(report)
    if report["error"]:
        return 2
    return 0 if report["ok"] else 1


def _resume_point(mission, args):
    """--resume: the interrupted run's state (gcs/run_state.py), or ResumeRefused saying why not."""
    if args.resume is None:
        return None
    if not args.attach:
        raise ResumeRefused(
            "--resume takes over a fleet that is still running: add --attach (a resumed run never "
            "launches, arms or takes off vehicles)"
        )
    if args.log_dir:
        raise ResumeRefused("--resume RUN_DIR is the run's directory (it writes there): drop --log-dir")
    run_dir = Path(args.resume) if args.resume else newest_run_dir(mission)
    return load_resume_point(run_dir, mission, args.clock)


def _write_html(args, mission, runner, report: dict) -> None:
    """report.html in the run directory (with what `gcs report RUN_DIR` needs to draw it again),
    once the run went ahead (a refused run leaves no directory), and at --report-html."""
    from gcs.report_html import write_report_html, write_run_files

    run_dir = runner.options.log_dir
    if run_dir.is_dir():
        page = write_run_files(run_dir, report, runner.trace, mission)
        print(f"gcs: report written to {page}")
    if args.report_html:
        write_report_html(Path(args.report_html), report, runner.trace, mission)
        print(f"gcs: report written to {args.report_html}")


def _print_summary(report: dict) -> None:
    m = report.get("metrics")
    print(
        f"gcs: mission {report['mission']}: {'OK' if report['ok'] else 'NOT OK'}"
        f" ({report['sim_duration_s']:.0f} s simulated in {report['wall_duration_s']:.0f} s)"
    )
    if report.get("error"):
        print(f"gcs: error: {report['error']}")
    if report.get("resumed"):
        print(f"gcs: resumed at mission time {report['resumed']['mission_time_s']:.1f} s")
    clock = report["clock"]
    if clock["mode"] == "lockstep":
        cap = clock["speedup_cap"]
        print(
            f"gcs: clock lockstep ({'uncapped' if cap is None else f'at most {cap:g}x'}), "
            f"{'deterministic' if clock['deterministic'] else 'NOT deterministic'}; "
            f"trajectory digest {report['trajectory_digest'][:16]}"
        )
    elif not clock["faithful"]:
        print(
            f"gcs: clock wall {clock['speedup']:g}x: NOT FAITHFUL to the mission (the machine fell behind: "
            f"{clock['behind'][0]}); use --clock lockstep"
        )
    for lost in report["vehicles_lost"]:
        print(f"gcs: {lost['id']} was lost at t = {lost['sim_time_s']:.1f} s: {lost['reason']}")
    if m:
        for name, c in m["criteria"].items():
            value = c["value"]
            shown = f"{value:.3f}" if isinstance(value, float) else json.dumps(value)
            print(f"gcs:   {'held' if c['held'] else 'FAILED':6s} {name}: {shown} (limit {c['limit']})")


if __name__ == "__main__":
    sys.exit(main())
