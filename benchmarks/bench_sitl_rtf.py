"""Real-time factor one SITL vehicle process reaches on its own, with its MAVLink output.

Run: .venv/bin/python benchmarks/bench_sitl_rtf.py [--quick] [--profile]

Starts `python -m sitl --sysid 1 --speedup K --out 127.0.0.1:PORT` (PORT: a UDP socket this
script bound first, so no port can collide) and listens on that socket, parsing with
mavproto.codec.DatagramParser. Simulated time is the time_boot_ms of LOCAL_POSITION_NED and
ATTITUDE; the real-time factor (RTF) is the simulated time advanced between the first and last
such message of a window divided by the wall time between their arrivals. Each window follows a
warm-up (2 s, then 10 s measured; --quick: 0.5 s, then 3 s).

Per process, two cases:
- idle: landed and disarmed, as booted.
- flying: armed once the GPS has a fix, NAV_TAKEOFF to home alt 488 + 5 m (PX4 SITL's default
  home altitude), then SET_POSITION_TARGET_LOCAL_NED velocity setpoints (a 2 m/s circle) at
  10 Hz simulated (paced on the received time_boot_ms, so 10 x RTF per wall second) and, after
  1 simulated second of streaming, DO_SET_MODE 129/6/0 (PX4 OFFBOARD). Measured in OFFBOARD.

--speedup 1000 means "as fast as it can": the process never sleeps and the RTF is its
throughput. --speedup 20 and 50 check whether it keeps up (achieved >= 98 % of asked).
Columns: msgs/s received per wall second, msgs per simulated second, the vehicle process's CPU
use over the window (utime + stime from /proc, Linux only) and this listener's own CPU use (it
must stay well below 100 % or it, not the vehicle, would set the measured pace).
The --speedup 1000 process runs with --param COM_OF_LOSS_T=30: flat out, PX4's 1 s offboard
timeout is ~10 ms wall, one scheduler slice on a busy machine; the 20x and 50x runs keep 1 s.
--profile adds one more --speedup 1000 run inside cProfile (python -m cProfile -m sitl) and
prints the process's top functions by own time: where a vehicle's wall time goes besides ticks.
Summary line: `rtf_idle X rtf_flying Y` (the --speedup 1000 process).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import pstats
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mavproto.codec import MAV, DatagramParser, new_mavlink
from mavproto.modes import FlightMode, px4_mode_from_custom_mode
from mavproto.setpoints import IGNORE_ACCELERATION, IGNORE_POSITION, IGNORE_YAW, IGNORE_YAW_RATE

ROOT = Path(__file__).resolve().parent.parent
HOME_ALT_M = 488.0  # PX4 SITL default home altitude (the sitl default home)
TAKEOFF_HEIGHT_M = 5.0
SETPOINT_PERIOD_S = 0.1  # 10 Hz simulated
VELOCITY_MASK = IGNORE_POSITION | IGNORE_ACCELERATION | IGNORE_YAW | IGNORE_YAW_RATE
KEEP_UP_FRACTION = 0.98
CLOCK_MSGS = (MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED, MAV.MAVLINK_MSG_ID_ATTITUDE)
PARSED_MSGS = (
    MAV.MAVLINK_MSG_ID_HEARTBEAT,
    MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    MAV.MAVLINK_MSG_ID_GPS_RAW_INT,
    MAV.MAVLINK_MSG_ID_COMMAND_ACK,
    MAV.MAVLINK_MSG_ID_STATUSTEXT,
)
MAV_LANDED_STATE_IN_AIR = 2


class BenchError(RuntimeError):
    pass


class Vehicle:
    """One `python -m sitl` process and the UDP socket it streams to."""

    def __init__(
        self, speedup: float, log_path: Path, profile_path: Path | None = None, extra_args: tuple = ()
    ) -> None:
        self.speedup = speedup
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        port = self.sock.getsockname()[1]
        self.mav = new_mavlink(255, 190)
        self.parser = DatagramParser(new_mavlink(255, 190))
        self.log_path = log_path
        self._log = open(log_path, "w", encoding="utf-8")
        argv = [sys.executable]
        if profile_path is not None:  # cProfile writes its stats when sitl exits on SIGTERM
            argv += ["-m", "cProfile", "-o", str(profile_path)]
        argv += ["-m", "sitl", "--sysid", "1", "--speedup", f"{speedup:g}"]
        argv += ["--out", f"127.0.0.1:{port}", *extra_args]
        self.proc = subprocess.Popen(
            argv, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT
        )
        self.addr: tuple[str, int] | None = None
        self.sim_s = math.nan  # latest time_boot_ms seen, in s
        self.messages = 0
        self.clock_samples: list[tuple[float, float]] | None = None  # (wall, sim) while measuring
        self.mode: FlightMode | None = None
        self.armed = False
        self.landed_state = 0
        self.gps_fix = False
        self.acks: dict[int, int] = {}
        self.texts: list[str] = []

    # ------------------------------------------------------------------ receiving
    def pump(self, timeout_s: float) -> None:
        """Drain the socket. The vehicle sends one frame per datagram; the clock messages (the
        bulk of the traffic) are read straight from the MAVLink 2 header and payload so the
        listener stays far ahead of a vehicle running flat out; frames this script acts on are
        parsed (and CRC-checked) by DatagramParser; the rest are only counted."""
        ready, _, _ = select.select([self.sock], [], [], timeout_s)
        if not ready:
            return
        recv = self.sock.recvfrom
        while True:
            try:
                data, addr = recv(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue
            now = time.monotonic()
            self.addr = addr
            n = len(data)
            if n >= 12 and data[0] == 0xFD and n == 12 + data[1] + (13 if data[2] & 1 else 0):
                self.messages += 1
                mid = data[7] | data[8] << 8 | data[9] << 16
                if mid in CLOCK_MSGS:
                    # time_boot_ms is the first payload field; MAVLink 2 strips trailing zeros.
                    self.sim_s = int.from_bytes(data[10 : 10 + min(4, data[1])], "little") / 1000.0
                    if self.clock_samples is not None:
                        self.clock_samples.append((now, self.sim_s))
                elif mid in PARSED_MSGS:
                    for msg in self.parser.parse(data):
                        self._on_message(msg)
                continue
            for msg in self.parser.parse(data):  # not a single MAVLink 2 frame: parse it all
                self.messages += 1
                self._on_message(msg)

    def _on_message(self, msg) -> None:
        mid = msg.get_msgId()
        if mid in CLOCK_MSGS:
            self.sim_s = msg.time_boot_ms / 1000.0
        elif mid == MAV.MAVLINK_MSG_ID_HEARTBEAT:
            self.mode = px4_mode_from_custom_mode(msg.custom_mode)
            self.armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        elif mid == MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            self.landed_state = msg.landed_state
        elif mid == MAV.MAVLINK_MSG_ID_GPS_RAW_INT:
            self.gps_fix = msg.fix_type >= 3
        elif mid == MAV.MAVLINK_MSG_ID_COMMAND_ACK:
            self.acks[msg.command] = msg.result
        elif mid == MAV.MAVLINK_MSG_ID_STATUSTEXT:
            text = msg.text
            self.texts.append(text.decode(errors="replace") if isinstance(text, bytes) else str(text))

    def run_until(self, done, wall_timeout_s: float, what: str, on_tick=None) -> None:
        deadline = time.monotonic() + wall_timeout_s
        while not done():
            if self.proc.poll() is not None:
                raise BenchError(f"vehicle process exited ({self.proc.returncode}) while waiting for {what}")
            if time.monotonic() > deadline:
                raise BenchError(f"timed out waiting for {what}; vehicle said {self.texts[-5:]}")
            self.pump(0.005)
            if on_tick is not None:
                on_tick()

    def run_for(self, wall_s: float, on_tick=None) -> None:
        end = time.monotonic() + wall_s
        self.run_until(lambda: time.monotonic() >= end, wall_s + 1.0, "the end of a window", on_tick)

    # ------------------------------------------------------------------ sending
    def send(self, msg) -> None:
        if self.addr is None:
            raise BenchError("vehicle address unknown (nothing received yet)")
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def command(self, command: int, params: tuple[float, ...], on_tick=None) -> None:
        """COMMAND_LONG, resent every 0.5 s wall until a COMMAND_ACK; raises unless ACCEPTED."""
        p = tuple(params) + (0.0,) * (7 - len(params))
        for attempt in range(6):
            self.acks.pop(command, None)
            self.send(self.mav.command_long_encode(1, 1, command, attempt, *p))
            try:
                self.run_until(lambda: command in self.acks, 0.5, f"ack of command {command}", on_tick)
            except BenchError:
                if self.proc.poll() is not None:
                    raise
                continue
            if self.acks[command] != MAV.MAV_RESULT_ACCEPTED:
                raise BenchError(
                    f"command {command} refused (result {self.acks[command]}); vehicle said {self.texts[-5:]}"
                )
            return
        raise BenchError(f"no COMMAND_ACK for command {command}")

    # ------------------------------------------------------------------ measuring
    def cpu_s(self) -> float:
        try:
            with open(f"/proc/{self.proc.pid}/stat", encoding="ascii") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            return math.nan

    def measure(self, warmup_s: float, window_s: float, on_tick=None) -> dict:
        self.run_for(warmup_s, on_tick)
        self.clock_samples = []
        m0, c0, l0, w0 = self.messages, self.cpu_s(), time.process_time(), time.monotonic()
        self.run_for(window_s, on_tick)
        m1, c1, l1, w1 = self.messages, self.cpu_s(), time.process_time(), time.monotonic()
        samples, self.clock_samples = self.clock_samples, None
        if len(samples) < 2 or samples[-1][0] <= samples[0][0]:
            raise BenchError("too few clock messages in the window")
        (wa, sa), (wb, sb) = samples[0], samples[-1]
        rtf = (sb - sa) / (wb - wa)
        msgs_per_s = (m1 - m0) / (w1 - w0)
        return {
            "rtf": rtf,
            "msgs_per_s": msgs_per_s,
            "msgs_per_sim_s": msgs_per_s / rtf if rtf > 0 else math.nan,
            "cpu_pct": 100.0 * (c1 - c0) / (w1 - w0),
            "listener_cpu_pct": 100.0 * (l1 - l0) / (w1 - w0),
            "sim_s": sb - sa,
        }

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.sock.close()
        self._log.close()


class SetpointStreamer:
    """Sends a velocity setpoint every 0.1 simulated seconds (a 2 m/s circle, level)."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self.next_s = -math.inf
        self.sent = 0

    def __call__(self) -> None:
        v = self.v
        t = v.sim_s
        if not t >= self.next_s:
            return
        # On schedule: the next period; fallen behind (or first call): one period from now.
        late = t - self.next_s > SETPOINT_PERIOD_S
        self.next_s = (t if late else self.next_s) + SETPOINT_PERIOD_S
        w = 0.2
        vx, vy = 2.0 * math.cos(w * t), 2.0 * math.sin(w * t)
        header = (int(t * 1000) & 0xFFFFFFFF, 1, 1, MAV.MAV_FRAME_LOCAL_NED, VELOCITY_MASK)
        position, velocity, accel_yaw_rate = (0.0, 0.0, 0.0), (vx, vy, 0.0), (0.0,) * 5
        v.send(v.mav.set_position_target_local_ned_encode(*header, *position, *velocity, *accel_yaw_rate))
        self.sent += 1


def bench_process(
    speedup: float, warmup_s: float, window_s: float, log_dir: Path, profile_path: Path | None = None
) -> list[tuple[str, dict]]:
    # Flat out, 1 simulated second (PX4's COM_OF_LOSS_T) is about 10 ms wall: less than one
    # scheduler time slice of a busy 2-core machine, so a listener that is descheduled once
    # would trip the offboard-loss failsafe. Only this case gets a longer timeout.
    extra = ("--param", "COM_OF_LOSS_T=30") if speedup >= 1000 else ()
    v = Vehicle(speedup, log_dir / f"sitl-x{speedup:g}.log", profile_path, extra)
    try:
        v.run_until(lambda: math.isfinite(v.sim_s), 20.0, "the vehicle's first telemetry")
        idle = v.measure(warmup_s, window_s)
        if v.armed:
            raise BenchError("the idle vehicle is armed")
        # Flying. At --speedup 20 the 3 s GPS fix delay is 0.15 s wall; allow startup slack.
        v.run_until(lambda: v.gps_fix, 30.0, "a GPS fix")
        v.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))
        v.command(MAV.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan, 0.0, 0.0, HOME_ALT_M + TAKEOFF_HEIGHT_M))
        v.run_until(
            lambda: v.landed_state == MAV_LANDED_STATE_IN_AIR and v.mode is FlightMode.HOLD,
            60.0,
            "takeoff complete (IN_AIR and HOLD)",
        )
        stream = SetpointStreamer(v)
        start_s = v.sim_s
        v.run_until(lambda: v.sim_s >= start_s + 1.0, 30.0, "1 s of setpoint streaming", stream)
        v.command(MAV.MAV_CMD_DO_SET_MODE, (129.0, 6.0, 0.0), stream)
        v.run_until(lambda: v.mode is FlightMode.OFFBOARD, 30.0, "OFFBOARD in the heartbeat", stream)
        flying = v.measure(warmup_s, window_s, stream)
        # A vehicle that fell back to HOLD (offboard-loss failsafe: this listener was held off
        # the CPU for longer than COM_OF_LOSS_T simulated) still flies; the row says so.
        flying["offboard_held"] = v.mode is FlightMode.OFFBOARD
        if not v.armed or v.landed_state != MAV_LANDED_STATE_IN_AIR:
            raise BenchError(f"vehicle stopped flying during the window; it said {v.texts[-5:]}")
        if not flying["offboard_held"]:
            print(f"  ({speedup:g}x: vehicle left OFFBOARD: {v.texts[-2:]})", file=sys.stderr)
        flying["setpoints"] = stream.sent
        return [("idle", idle), ("flying", flying)]
    except BenchError:
        tail = v.log_path.read_text(encoding="utf-8")[-2000:]
        print(f"vehicle log {v.log_path}:\n{tail}", file=sys.stderr)
        raise
    finally:
        v.stop()


def profile_process(warmup_s: float, window_s: float, tmp: Path, top: int = 15) -> None:
    """The --speedup 1000 idle + flying run again, inside cProfile; top functions by own time."""
    path = tmp / "sitl.prof"
    bench_process(1000.0, warmup_s, window_s, tmp, profile_path=path)
    if not path.exists():
        print("\ncProfile wrote no stats (did the vehicle exit cleanly on SIGTERM?)")
        return
    stats = pstats.Stats(str(path))
    rows = sorted(
        ((tt, ct, nc, f"{Path(f).name}:{line}({name})" if f != "~" else name))
        for (f, line, name), (_cc, nc, tt, ct, _callers) in stats.stats.items()
    )[::-1]
    total = stats.total_tt
    print(f"\ncProfile of the --speedup 1000 process (idle + flying, whole life), top {top} by own time")
    print(f"{'own s':>7}  {'own %':>6}  {'cum s':>7}  {'calls':>9}  function")
    for tt, ct, nc, label in rows[:top]:
        print(f"{tt:7.3f}  {100.0 * tt / total:6.1f}  {ct:7.3f}  {nc:9d}  {label}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick", action="store_true", help="0.5 s warm-up and 3 s windows instead of 2 s and 10 s"
    )
    ap.add_argument(
        "--profile",
        action="store_true",
        help="also run the --speedup 1000 case under cProfile and print where the process spends its time",
    )
    args = ap.parse_args()
    warmup_s, window_s = (0.5, 3.0) if args.quick else (2.0, 10.0)
    print(
        f"python {platform.python_version()}, nproc {os.cpu_count()}; one vehicle, 400 Hz physics, "
        f"warm-up {warmup_s:g} s, window {window_s:g} s wall; load average {os.getloadavg()[0]:.2f}"
    )
    print(
        f"\n{'asked':>6}  {'state':7s}  {'achieved':>8}  {'of asked':>8}  {'keeps up':>8}"
        f"  {'msgs/s':>7}  {'msgs/sim s':>10}  {'cpu %':>6}  {'listen %':>8}  {'sim s':>7}  offboard"
    )
    results: dict[tuple[float, str], dict] = {}
    with tempfile.TemporaryDirectory(prefix="bench_sitl_rtf-") as tmp:
        for speedup in (1000.0, 50.0, 20.0):
            for state, r in bench_process(speedup, warmup_s, window_s, Path(tmp)):
                results[(speedup, state)] = r
                frac = r["rtf"] / speedup
                asked = speedup < 1000
                shown = f"{100 * frac:7.1f}%" if asked else f"{'-':>8}"
                keeps = ("yes" if frac >= KEEP_UP_FRACTION else "NO") if asked else "-"
                held = r.get("offboard_held")
                offboard = "-" if held is None else "held" if held else "LOST (failsafe)"
                print(
                    f"{speedup:6g}  {state:7s}  {r['rtf']:8.1f}  {shown}  {keeps:>8}  {r['msgs_per_s']:7.0f}"
                    f"  {r['msgs_per_sim_s']:10.1f}  {r['cpu_pct']:6.0f}  {r['listener_cpu_pct']:8.0f}"
                    f"  {r['sim_s']:7.1f}  {offboard}",
                    flush=True,
                )
        if args.profile:
            profile_process(warmup_s, window_s, Path(tmp))
    print(f"\nload average at the end {os.getloadavg()[0]:.2f} (shared machine: other processes run too)")
    idle, flying = results[(1000.0, "idle")], results[(1000.0, "flying")]
    print(f"\nrtf_idle {idle['rtf']:.1f} rtf_flying {flying['rtf']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
