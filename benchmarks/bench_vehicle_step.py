"""Per-call cost of the vehicle's hot loop: physics step, PID controller, and the autopilot tick.

Run: .venv/bin/python benchmarks/bench_vehicle_step.py [--quick]

What is timed (microseconds per call, median and p95 over repeated batches; each batch is timed
with time.perf_counter_ns and divided by its number of calls):
- `vehicles.quadcopter.step` alone, on inputs recorded from a closed-loop flight (so attitude,
  rates and rotor commands are those of a real hover or manoeuvre, not synthetic values):
  hovering (position hold at 5 m) and manoeuvring (a changing velocity and yaw-rate setpoint).
- `CascadedPidController.update` alone, on the manoeuvring inputs (the outer position/velocity
  loop runs every 4th call, so the per-call figure is the 400 Hz average).
- `Autopilot.tick()`, the full per-physics-step cost a SITL vehicle pays (failsafe checks at
  10 Hz, mode and leg logic, controller or guidance, physics, battery and electrical power,
  navigation filter, land detector), for every vehicle ("quad", "plane") and dialect ("px4",
  "ardupilot"). Each autopilot is built as the SITL process builds it
  (`sitl.vehicle_process.build_autopilot(VehicleConfig(...))`), ticked 3 simulated seconds for
  the GPS fix, armed and taken off (quad: NAV_TAKEOFF to 5 m; plane: TAKEOFF mode to
  MIS_TAKEOFF_ALT / TKOFF_ALT = 30 m), then flown in one of two ways:
  - OFFBOARD (ArduPilot: GUIDED) on a moving velocity setpoint sent at 10 Hz simulated (quad:
    a 3 m/s circle with climb/sink and yaw rate; plane: a 15 m/s course turning at 0.1 rad/s);
  - a goto leg (DO_REPOSITION 5 km north; PX4 flies it in HOLD, ArduPilot in GUIDED): the
    commander's own leg logic (carrot or pursuit setpoint) runs every tick.
  Each batch is one setpoint period (40 ticks); setpoints and re-issued repositions are sent
  between batches, outside the timed region. Without GPS noise (the navigation filter is
  bypassed: estimate = truth) and, for the PX4 OFFBOARD rows, with GpsSpec(1.0, 3.0, 0.1)
  (filter propagation every tick, a fix fused 5 times a second).
- The per-tick pieces timed alone, on a vehicle in the same state (PX4 dialect): battery step,
  electrical power, the 10 Hz failsafe checks (per call, and spread over the 40 ticks between
  two calls), the offboard-stream check, the mode/leg setpoint, the land detector, and for the
  plane the guidance configuration check its airframe runs every tick.
- The "loop overhead" and "call overhead" rows are the same loops with an empty body or an
  empty function; they are included in the other rows (not subtracted).

Then cProfile over 20 000 ticks (no noise) of four flights (quad and plane, OFFBOARD and goto
leg; PX4): the top functions by own time with their calls per tick, and the share
of the tick spent in the new per-tick work (battery + electrical power, leg logic, failsafes).
Summary line: `tick_us X physics_us Y control_us Z plane_tick_us W` (medians, no noise, PX4,
OFFBOARD; physics = manoeuvring).
"""

from __future__ import annotations

import argparse
import cProfile
import math
import os
import platform
import pstats
import statistics
import time
from collections.abc import Callable

from mavproto.modes import FlightMode
from sitl.autopilot.commander import Autopilot
from sitl.vehicle_process import VehicleConfig, build_autopilot
from vehicles import quadcopter
from vehicles.battery import Battery
from vehicles.control.pid import CascadedPidController
from vehicles.control.setpoint import Setpoint, hold_position
from vehicles.environment import GpsSpec
from vehicles.quadcopter import QuadParams, QuadState
from vehicles.simulated_quad import PHYSICS_RATE_HZ

DT_S = 1.0 / PHYSICS_RATE_HZ
TICKS_PER_SETPOINT = int(round(PHYSICS_RATE_HZ / 10.0))  # 10 Hz setpoints at 400 Hz physics
CHECKS_EVERY_TICKS = TICKS_PER_SETPOINT  # the commander's failsafe checks run at 10 Hz
NOISY_GPS = GpsSpec(1.0, 3.0, 0.1)
QUAD_TAKEOFF_M = 5.0
PLANE_TAKEOFF_M = 30.0
GOTO_M = 5000.0  # DO_REPOSITION this far north; re-issued when less than REISSUE_M is left
REISSUE_M = 1500.0
TAKEOFF_ALT_PARAM = {"px4": "MIS_TAKEOFF_ALT", "ardupilot": "TKOFF_ALT"}
CONFIGS = (("quad", "px4"), ("quad", "ardupilot"), ("plane", "px4"), ("plane", "ardupilot"))


def manoeuvre_setpoint(t_s: float) -> Setpoint:
    """A velocity setpoint that keeps changing: a 3 m/s circle, a gentle climb/sink, yaw rate."""
    w = 0.4
    return Setpoint(
        velocity_ned_mps=(3.0 * math.cos(w * t_s), 3.0 * math.sin(w * t_s), 0.5 * math.sin(0.3 * t_s)),
        yaw_rate_radps=0.3 * math.cos(0.2 * t_s),
    )


def plane_setpoint(t_s: float) -> Setpoint:
    """Velocity only, for a plane: course turning at 0.1 rad/s, 15 m/s airspeed, level."""
    w = 0.1
    return Setpoint(velocity_ned_mps=(15.0 * math.cos(w * t_s), 15.0 * math.sin(w * t_s), 0.0))


def setpoint_for(vehicle: str) -> Callable[[float], Setpoint]:
    return plane_setpoint if vehicle == "plane" else manoeuvre_setpoint


# ---------------------------------------------------------------------------- recorded inputs
def record_closed_loop(n_ticks: int, manoeuvre: bool):
    """Fly the bare controller + physics (no autopilot) and record every call's inputs.

    Returns (physics_inputs, control_inputs): per tick (state, rotor_cmd) and
    (position, velocity, attitude, rates, setpoint).
    """
    p = QuadParams()
    hover = p.hover_rpm
    state = QuadState(position_ned_m=(0.0, 0.0, -5.0), rotor_speeds_rpm=(hover,) * 4, on_ground=False)
    ctrl = CascadedPidController(p)
    wind = (0.0, 0.0, 0.0)
    hold = hold_position((0.0, 0.0, -5.0), 0.0)
    physics, control = [], []
    warmup = int(2.0 * PHYSICS_RATE_HZ)
    for k in range(warmup + n_ticks):
        t = k * DT_S
        sp = manoeuvre_setpoint(t) if manoeuvre else hold
        args = (state.position_ned_m, state.velocity_ned_mps, state.attitude_q, state.body_rates_radps, sp)
        out = ctrl.update(*args, DT_S)
        if k >= warmup:
            physics.append((state, out.rotor_cmd_rpm))
            control.append(args)
        state = quadcopter.step(state, out.rotor_cmd_rpm, wind, DT_S, p)
    if state.on_ground:
        raise RuntimeError("recording flight hit the ground; the benchmark inputs are not a flight")
    return physics, control


def bench_physics(inputs, batch: int, repeats: int) -> list[float]:
    step = quadcopter.step
    params = QuadParams()
    wind = (0.0, 0.0, 0.0)
    chunks = [inputs[i : i + batch] for i in range(0, len(inputs) - batch + 1, batch)]
    out = []
    for r in range(repeats):
        chunk = chunks[r % len(chunks)]
        t0 = time.perf_counter_ns()
        for state, cmd in chunk:
            step(state, cmd, wind, DT_S, params)
        out.append((time.perf_counter_ns() - t0) / batch / 1000.0)
    return out


def bench_control(inputs, batch: int, repeats: int) -> list[float]:
    ctrl = CascadedPidController(QuadParams())
    update = ctrl.update
    chunks = [inputs[i : i + batch] for i in range(0, len(inputs) - batch + 1, batch)]
    out = []
    for r in range(repeats):
        chunk = chunks[r % len(chunks)]
        t0 = time.perf_counter_ns()
        for pos, vel, q, rates, sp in chunk:
            update(pos, vel, q, rates, sp, DT_S)
        out.append((time.perf_counter_ns() - t0) / batch / 1000.0)
    return out


def bench_loop_overhead(inputs, batch: int, repeats: int) -> list[float]:
    chunks = [inputs[i : i + batch] for i in range(0, len(inputs) - batch + 1, batch)]
    out = []
    for r in range(repeats):
        chunk = chunks[r % len(chunks)]
        t0 = time.perf_counter_ns()
        for _state, _cmd in chunk:
            pass
        out.append((time.perf_counter_ns() - t0) / batch / 1000.0)
    return out


# ---------------------------------------------------------------------------- autopilot
def airborne_autopilot(vehicle: str, dialect: str, gps: GpsSpec) -> Autopilot:
    """An Autopilot built as the SITL process builds it, armed and taken off, holding."""
    ap = build_autopilot(VehicleConfig(sysid=1, vehicle=vehicle, dialect=dialect, gps=gps, seed=1))
    while ap.t_s < 3.0 + 0.1:  # GPS fix after fix_delay_s = 3 s
        ap.tick()
    if ap.arm() != 0:
        raise RuntimeError(f"{vehicle}/{dialect}: arming refused: {list(ap.status_texts)}")
    if vehicle == "plane":  # planes take off in TAKEOFF mode, to the takeoff altitude parameter
        ap.params.set(TAKEOFF_ALT_PARAM[dialect], PLANE_TAKEOFF_M)
        result = ap.request_mode(FlightMode.TAKEOFF)
    else:  # NAV_TAKEOFF, param7 AMSL (ArduCopter takes off from LOITER/GUIDED, which it boots in)
        result = ap.takeoff(ap.home.alt_m + QUAD_TAKEOFF_M)
    if result != 0:
        raise RuntimeError(f"{vehicle}/{dialect}: takeoff refused: {list(ap.status_texts)}")
    deadline = ap.t_s + 120.0
    while ap.mode is FlightMode.TAKEOFF and ap.t_s < deadline:
        ap.tick()
    if ap.mode is not FlightMode.HOLD or ap.landed:
        raise RuntimeError(
            f"{vehicle}/{dialect}: takeoff did not complete: mode {ap.mode}, {list(ap.status_texts)}"
        )
    return ap


def offboard_autopilot(vehicle: str, dialect: str, gps: GpsSpec) -> Autopilot:
    """Airborne, then OFFBOARD (GUIDED) on the vehicle's moving velocity setpoint."""
    ap = airborne_autopilot(vehicle, dialect, gps)
    setpoint = setpoint_for(vehicle)
    # Stream for half a second before asking for OFFBOARD, as a GCS does (PX4 needs it).
    for _ in range(5):
        ap.set_offboard_setpoint(setpoint(ap.t_s))
        for _ in range(TICKS_PER_SETPOINT):
            ap.tick()
    if ap.request_mode(FlightMode.OFFBOARD) != 0:
        raise RuntimeError(f"{vehicle}/{dialect}: OFFBOARD refused: {list(ap.status_texts)}")
    return ap


def _reposition_north(ap: Autopilot) -> None:
    n, e, d = ap.sim.estimate().position_ned_m
    if ap.reposition((n + GOTO_M, e, d), math.nan, True) != 0:
        raise RuntimeError(f"reposition refused: {list(ap.status_texts)}")


def goto_autopilot(vehicle: str, dialect: str, gps: GpsSpec) -> Autopilot:
    """Airborne, then flying a DO_REPOSITION goto leg (PX4 in HOLD, ArduPilot in GUIDED)."""
    ap = airborne_autopilot(vehicle, dialect, gps)
    _reposition_north(ap)
    for _ in range(TICKS_PER_SETPOINT):
        ap.tick()
    return ap


def _goto_between_batches(ap: Autopilot) -> None:
    leg = ap._legs[0] if ap._legs else None  # the benchmark peeks: is the goto leg still far off?
    if (
        leg is None
        or leg.kind != "goto"
        or leg.target_ned_m[0] - ap.sim.estimate().position_ned_m[0] < REISSUE_M
    ):
        _reposition_north(ap)


def check_still_flying(ap: Autopilot, mode: FlightMode, what: str) -> None:
    if ap.mode is not mode or ap.landed or ap.sim.state.on_ground or not ap.armed:
        raise RuntimeError(f"{what}: vehicle left {mode.value} flight (mode {ap.mode}, landed {ap.landed})")


class Flight:
    """One flying autopilot and what is done between batches to keep it flying the same way."""

    def __init__(self, vehicle: str, dialect: str, how: str, gps: GpsSpec) -> None:
        self.vehicle, self.dialect, self.how = vehicle, dialect, how
        if how == "offboard":
            self.ap = offboard_autopilot(vehicle, dialect, gps)
            self.mode = FlightMode.OFFBOARD
            setpoint = setpoint_for(vehicle)
            ap = self.ap
            self.between = lambda: ap.set_offboard_setpoint(setpoint(ap.t_s))
        else:
            self.ap = goto_autopilot(vehicle, dialect, gps)
            self.mode = self.ap.mode
            ap = self.ap
            self.between = lambda: _goto_between_batches(ap)

    def check(self, what: str) -> None:
        check_still_flying(self.ap, self.mode, f"{self.vehicle}/{self.dialect} {self.how} {what}")


def bench_tick(flight: Flight, repeats: int) -> list[float]:
    tick = flight.ap.tick
    between = flight.between
    batch = range(TICKS_PER_SETPOINT)
    out = []
    for _ in range(repeats):
        between()
        t0 = time.perf_counter_ns()
        for _ in batch:
            tick()
        out.append((time.perf_counter_ns() - t0) / TICKS_PER_SETPOINT / 1000.0)
    flight.check("tick benchmark")
    return out


# ---------------------------------------------------------------------------- per-tick pieces
def time_calls(fn: Callable[[], object], batch: int, repeats: int) -> list[float]:
    out = []
    calls = range(batch)
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in calls:
            fn()
        out.append((time.perf_counter_ns() - t0) / batch / 1000.0)
    return out


def tick_pieces(vehicle: str, batch: int, repeats: int) -> list[tuple[str, float, list[float]]]:
    """(label, calls per tick, us per call) of the per-tick work, each piece timed alone (PX4).

    Each runs on its own throw-away autopilot flying like the tick benchmark (the leg setpoint
    moves that vehicle's carrot, the land detector runs on a frozen state); the battery is a
    separate pack of the same parameters, stepped at the power the vehicle draws in flight."""
    off = Flight(vehicle, "px4", "offboard", GpsSpec())
    goto = Flight(vehicle, "px4", "goto", GpsSpec())
    ap, gap = off.ap, goto.ap
    power_w = ap.airframe.electrical_power_w()
    pack = Battery(ap.battery.params)
    step = pack.step
    armed = ap.armed
    rows = [
        ("call overhead (empty function)", 1.0, time_calls(lambda: None, batch, repeats)),
        ("Battery.step", 1.0, time_calls(lambda: step(power_w, DT_S), batch, repeats)),
        ("airframe.electrical_power_w", 1.0, time_calls(ap.airframe.electrical_power_w, batch, repeats)),
        ("Autopilot._periodic_checks (10 Hz)", 1.0 / CHECKS_EVERY_TICKS,
         time_calls(ap._periodic_checks, batch, repeats)),
        ("Autopilot._check_offboard_stream", 1.0, time_calls(ap._check_offboard_stream, batch, repeats)),
        ("Autopilot._mode_setpoint OFFBOARD", 1.0, time_calls(ap._mode_setpoint, batch, repeats)),
        ("Autopilot._mode_setpoint goto leg", 1.0, time_calls(gap._mode_setpoint, batch, repeats)),
        ("airframe.update_landed", 1.0,
         time_calls(lambda: ap.airframe.update_landed(armed, True, DT_S), batch, repeats)),
        ("Autopilot._auto_disarm", 1.0, time_calls(ap._auto_disarm, batch, repeats)),
    ]  # fmt: skip
    if vehicle == "plane":
        af = ap.airframe
        rows.append(
            (
                "PlaneFlight.guidance_for",
                1.0,
                time_calls(lambda: af.flight.guidance_for(af.sim.params), batch, repeats),
            )
        )
    return rows


# ---------------------------------------------------------------------------- profile
GROUPS = {
    "Battery.step": ("battery.py", "step"),
    "electrical power": ("airframes.py", "electrical_power_w"),
    "plane electrical power": ("plane_airframe.py", "electrical_power_w"),
    "mode / leg setpoint (commander)": ("commander.py", "_mode_setpoint"),
    "failsafe checks (10 Hz)": ("commander.py", "_periodic_checks"),
    "offboard-stream check": ("commander.py", "_check_offboard_stream"),
    "airframe.step (control/guidance + physics)": ("airframes.py", "step"),
    "plane airframe.step (guidance + physics)": ("plane_airframe.py", "step"),
    "land detector": ("airframes.py", "update_landed"),
    "plane land detector": ("plane_airframe.py", "update_landed"),
}


def profile_ticks(flight: Flight, n: int, top: int) -> None:
    ap = flight.ap
    tick = ap.tick
    between = flight.between
    prof = cProfile.Profile()
    prof.enable()
    for k in range(n):
        if k % TICKS_PER_SETPOINT == 0:
            between()
        tick()
    prof.disable()
    flight.check("profile")
    stats = pstats.Stats(prof).stats
    tick_cum = next(
        v[3] for (p, _l, name), v in stats.items() if name == "tick" and p.endswith("commander.py")
    )
    rows = []
    for (path, line, name), (_cc, ncalls, tottime, cumtime, _callers) in stats.items():
        if name == "<method 'disable' of '_lsprof.Profiler' objects>":
            continue
        rows.append((tottime, cumtime, ncalls, _short(path, line, name)))
    rows.sort(reverse=True)
    print(
        f"\ncProfile: {n} Autopilot ticks, {flight.vehicle} {flight.dialect} {flight.how} (no noise), "
        f"top {top} by own time; % of the tick's cumulative time"
    )
    print(f"{'own s':>7}  {'own %':>6}  {'cum %':>6}  {'calls/tick':>10}  function")
    for tottime, cumtime, ncalls, label in rows[:top]:
        print(
            f"{tottime:7.3f}  {100.0 * tottime / tick_cum:6.1f}  {100.0 * cumtime / tick_cum:6.1f}"
            f"  {ncalls / n:10.3f}  {label}"
        )
    shares = []
    for group, (file, func) in GROUPS.items():
        cum = [v[3] for (p, _l, name), v in stats.items() if name == func and os.path.basename(p) == file]
        if cum and sum(cum) > 0:
            shares.append(f"{group} {100.0 * sum(cum) / tick_cum:.1f} %")
    print("cumulative shares of the tick: " + "; ".join(shares))


def _short(path: str, line: int, name: str) -> str:
    if path == "~":
        return name
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    if path.startswith(root):
        path = os.path.relpath(path, root)
    else:
        path = os.path.basename(path)
    return f"{path}:{line}({name})"


# ---------------------------------------------------------------------------- main
def summarize(values: list[float]) -> tuple[float, float]:
    ordered = sorted(values)
    p95 = ordered[min(len(ordered) - 1, int(math.ceil(0.95 * len(ordered))) - 1)]
    return statistics.median(ordered), p95


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer batches and a shorter profile")
    args = ap.parse_args()
    batch = 400  # one simulated second of 400 Hz calls per batch
    repeats = 60 if args.quick else 400
    tick_repeats = 300 if args.quick else 2000  # batches of 40 ticks (one setpoint period)
    piece_repeats = 100 if args.quick else 500
    profile_n = 4000 if args.quick else 20_000
    record_n = 4000 if args.quick else 8000

    print(
        f"python {platform.python_version()} ({platform.python_implementation()}), "
        f"nproc {os.cpu_count()}, {platform.machine()}; physics {PHYSICS_RATE_HZ:g} Hz; "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    hover_phys, _ = record_closed_loop(record_n, manoeuvre=False)
    man_phys, man_ctrl = record_closed_loop(record_n, manoeuvre=True)

    rows: list[tuple[str, int, list[float]]] = []
    rows.append(("loop overhead (empty body)", batch, bench_loop_overhead(man_phys, batch, repeats)))
    rows.append(("quadcopter.step, hovering", batch, bench_physics(hover_phys, batch, repeats)))
    rows.append(("quadcopter.step, manoeuvring", batch, bench_physics(man_phys, batch, repeats)))
    rows.append(("CascadedPidController.update", batch, bench_control(man_ctrl, batch, repeats)))
    print(
        f"\n{'what':44s}  {'calls/batch':>11}  {'batches':>7}  {'median us':>9}  {'p95 us':>7}  {'max Hz':>8}"
    )
    medians = {}
    for label, per_batch, values in rows:
        med, p95 = summarize(values)
        medians[label] = med
        print(f"{label:44s}  {per_batch:11d}  {len(values):7d}  {med:9.2f}  {p95:7.2f}  {1e6 / med:8.0f}")

    # Autopilot.tick per vehicle, dialect and way of flying.
    cases = [(v, d, how, GpsSpec(), "") for v, d in CONFIGS for how in ("offboard", "goto")]
    cases += [(v, "px4", "offboard", NOISY_GPS, ", GPS noise") for v in ("quad", "plane")]
    print(
        f"\nAutopilot.tick, batches of {TICKS_PER_SETPOINT} ticks (one setpoint period),"
        f" {tick_repeats} batches"
    )
    print(
        f"{'vehicle':7s}  {'dialect':9s}  {'flying':22s}  {'median us':>9}  {'p95 us':>7}"
        f"  {'% core at 1x':>13}  {'tick-bound RTF':>14}"
    )
    ticks: dict[tuple[str, str, str], float] = {}
    for vehicle, dialect, how, gps, note in cases:
        med, p95 = summarize(bench_tick(Flight(vehicle, dialect, how, gps), tick_repeats))
        ticks[(vehicle, dialect, how + note)] = med
        flying = ("OFFBOARD" if dialect == "px4" else "GUIDED") if how == "offboard" else "goto leg"
        flying += note
        print(
            f"{vehicle:7s}  {dialect:9s}  {flying:22s}  {med:9.2f}  {p95:7.2f}"
            f"  {med * PHYSICS_RATE_HZ / 1e4:13.1f}  {1e6 / (med * PHYSICS_RATE_HZ):14.0f}",
            flush=True,
        )
    for vehicle in ("quad", "plane"):
        for how in ("offboard", "goto"):
            ratio = ticks[(vehicle, "ardupilot", how)] / ticks[(vehicle, "px4", how)]
            print(f"  {vehicle} {how}: ardupilot / px4 = {ratio:.3f}")

    # The per-tick pieces, each alone.
    print(f"\nper-tick pieces timed alone (PX4), batches of {batch} calls, {piece_repeats} batches")
    print(f"{'piece':40s}  {'quad us/call':>12}  {'us/tick':>8}  {'plane us/call':>13}  {'us/tick':>8}")
    pieces = {}
    for vehicle in ("quad", "plane"):
        timed = tick_pieces(vehicle, batch, piece_repeats)
        pieces[vehicle] = {label: (per, summarize(values)[0]) for label, per, values in timed}
    for label in pieces["plane"]:
        cells = []
        for vehicle in ("quad", "plane"):
            if label in pieces[vehicle]:
                per, us = pieces[vehicle][label]
                cells.append(f"{us:{12 if vehicle == 'quad' else 13}.3f}  {us * per:8.3f}")
            else:
                cells.append(f"{'-':>{12 if vehicle == 'quad' else 13}}  {'-':>8}")
        print(f"{label:40s}  {cells[0]}  {cells[1]}")
    for vehicle in ("quad", "plane"):
        p = pieces[vehicle]
        new_work = p["Battery.step"][1] + p["airframe.electrical_power_w"][1]
        new_work += p["Autopilot._periodic_checks (10 Hz)"][1] / CHECKS_EVERY_TICKS
        tick_us = ticks[(vehicle, "px4", "offboard")]
        print(
            f"  {vehicle}: battery + power + failsafe checks = {new_work:.2f} us/tick"
            f" ({100.0 * new_work / tick_us:.1f} % of the {tick_us:.2f} us OFFBOARD tick)"
        )

    print()
    top = 10 if args.quick else 14
    for vehicle, how in (("quad", "offboard"), ("quad", "goto"), ("plane", "offboard"), ("plane", "goto")):
        profile_ticks(Flight(vehicle, "px4", how, GpsSpec()), profile_n, top)

    tick_us = ticks[("quad", "px4", "offboard")]
    print(
        f"\none quad at 400 Hz spends {tick_us * PHYSICS_RATE_HZ / 1e4:.1f} % of a core on ticks alone, "
        f"i.e. tick-bound real-time factor <= {1e6 / (tick_us * PHYSICS_RATE_HZ):.0f}"
    )
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    print(
        f"\ntick_us {tick_us:.2f} physics_us {medians['quadcopter.step, manoeuvring']:.2f}"
        f" control_us {medians['CascadedPidController.update']:.2f}"
        f" plane_tick_us {ticks[('plane', 'px4', 'offboard')]:.2f}"
    )


if __name__ == "__main__":
    main()
