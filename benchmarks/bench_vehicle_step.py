"""Per-call cost of the vehicle's hot loop: physics step, PID controller, and the autopilot tick.

Run: .venv/bin/python benchmarks/bench_vehicle_step.py [--quick]

What is timed (microseconds per call, median and p95 over repeated batches; each batch is timed
with time.perf_counter_ns and divided by its number of calls):
- `vehicles.quadcopter.step` alone, on inputs recorded from a closed-loop flight (so attitude,
  rates and rotor commands are those of a real hover or manoeuvre, not synthetic values):
  hovering (position hold at 5 m) and manoeuvring (a changing velocity and yaw-rate setpoint).
- `CascadedPidController.update` alone, on the manoeuvring inputs (the outer position/velocity
  loop runs every 4th call, so the per-call figure is the 400 Hz average).
- `Autopilot.tick()`, the full per-physics-step cost a SITL vehicle pays (mode logic, controller,
  physics, navigation filter, land detector), built like sitl/vehicle_process.py: SimulatedQuad
  + ParamTable + Autopilot; ticked 3 simulated seconds for the GPS fix, armed, taken off to 5 m,
  then flown in OFFBOARD on a moving velocity setpoint sent at 10 Hz simulated. Each batch is one
  setpoint period (40 ticks); the setpoint is updated between batches, outside the timed region.
  Run without GPS noise (the navigation filter is bypassed: estimate = truth) and with
  GpsSpec(1.0, 3.0, 0.1) (filter propagation every tick, a fix fused 5 times a second).
- The "loop overhead" row is the same batch loop with an empty body; it is included in every
  other row (not subtracted).

Then cProfile over 20 000 OFFBOARD ticks (no noise), top 10 functions by cumulative time.
Summary line: `tick_us X physics_us Y control_us Z` (medians, no noise; physics = manoeuvring).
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

from mavproto.modes import FlightMode
from sitl.autopilot.commander import Autopilot
from sitl.autopilot.params import ParamTable
from vehicles import quadcopter
from vehicles.control.pid import CascadedPidController
from vehicles.control.setpoint import Setpoint, hold_position
from vehicles.environment import GpsSpec, SteadyWind
from vehicles.frames import GeoPoint
from vehicles.quadcopter import QuadParams, QuadState, level_state_on_ground
from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad

DT_S = 1.0 / PHYSICS_RATE_HZ
HOME = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL default home, as sitl/vehicle_process.py
TICKS_PER_SETPOINT = int(round(PHYSICS_RATE_HZ / 10.0))  # 10 Hz setpoints at 400 Hz physics
NOISY_GPS = GpsSpec(1.0, 3.0, 0.1)


def manoeuvre_setpoint(t_s: float) -> Setpoint:
    """A velocity setpoint that keeps changing: a 3 m/s circle, a gentle climb/sink, yaw rate."""
    w = 0.4
    return Setpoint(
        velocity_ned_mps=(3.0 * math.cos(w * t_s), 3.0 * math.sin(w * t_s), 0.5 * math.sin(0.3 * t_s)),
        yaw_rate_radps=0.3 * math.cos(0.2 * t_s),
    )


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
def offboard_autopilot(gps: GpsSpec) -> Autopilot:
    """An Autopilot flying OFFBOARD at 5 m, built and brought there as the SITL process does."""
    params = ParamTable()
    quad = SimulatedQuad(QuadParams(), level_state_on_ground((0.0, 0.0, 0.0), 0.0), SteadyWind(), gps, seed=1)
    ap = Autopilot(quad, params, HOME, DT_S)
    while ap.t_s < 3.0 + 0.1:  # GPS fix after fix_delay_s = 3 s
        ap.tick()
    if ap.arm() != 0:
        raise RuntimeError(f"arming refused: {list(ap.status_texts)}")
    if ap.takeoff(HOME.alt_m + 5.0) != 0:
        raise RuntimeError(f"takeoff refused: {list(ap.status_texts)}")
    deadline = ap.t_s + 30.0
    while ap.mode is FlightMode.TAKEOFF and ap.t_s < deadline:
        ap.tick()
    if ap.mode is not FlightMode.HOLD or ap.landed:
        raise RuntimeError(f"takeoff did not complete: mode {ap.mode}, {list(ap.status_texts)}")
    # Stream for half a second before asking for OFFBOARD, as a GCS does.
    for _ in range(5):
        ap.set_offboard_setpoint(manoeuvre_setpoint(ap.t_s))
        for _ in range(TICKS_PER_SETPOINT):
            ap.tick()
    if ap.request_mode(FlightMode.OFFBOARD) != 0:
        raise RuntimeError(f"OFFBOARD refused: {list(ap.status_texts)}")
    return ap


def check_still_flying(ap: Autopilot, what: str) -> None:
    if ap.mode is not FlightMode.OFFBOARD or ap.landed or ap.quad.state.on_ground:
        raise RuntimeError(f"{what}: vehicle left OFFBOARD flight (mode {ap.mode}, landed {ap.landed})")


def bench_tick(gps: GpsSpec, repeats: int) -> list[float]:
    ap = offboard_autopilot(gps)
    tick = ap.tick
    batch = range(TICKS_PER_SETPOINT)
    out = []
    for _ in range(repeats):
        ap.set_offboard_setpoint(manoeuvre_setpoint(ap.t_s))
        t0 = time.perf_counter_ns()
        for _ in batch:
            tick()
        out.append((time.perf_counter_ns() - t0) / TICKS_PER_SETPOINT / 1000.0)
    check_still_flying(ap, "tick benchmark")
    return out


def _run_ticks(ap: Autopilot, n: int) -> None:
    tick = ap.tick
    for k in range(n):
        if k % TICKS_PER_SETPOINT == 0:
            ap.set_offboard_setpoint(manoeuvre_setpoint(ap.t_s))
        tick()


def profile_ticks(n: int, top: int = 10) -> None:
    ap = offboard_autopilot(GpsSpec())
    prof = cProfile.Profile()
    prof.enable()
    _run_ticks(ap, n)
    prof.disable()
    check_still_flying(ap, "profile")
    stats = pstats.Stats(prof)
    rows = []
    for (path, line, name), (_cc, ncalls, tottime, cumtime, _callers) in stats.stats.items():
        if name == "<method 'disable' of '_lsprof.Profiler' objects>":
            continue
        rows.append((cumtime, tottime, ncalls, _short(path, line, name)))
    rows.sort(reverse=True)
    total = max(r[0] for r in rows)
    print(f"\ncProfile: {n} Autopilot ticks in OFFBOARD (no noise), top {top} by cumulative time")
    print("(times under cProfile are inflated by its per-call cost; read the shares, not the us)")
    print(f"{'cum s':>7}  {'cum %':>6}  {'own s':>7}  {'calls':>8}  {'us/call':>10}  function")
    for cumtime, tottime, ncalls, label in rows[:top]:
        print(
            f"{cumtime:7.3f}  {100.0 * cumtime / total:6.1f}  {tottime:7.3f}  {ncalls:8d}"
            f"  {1e6 * cumtime / ncalls:10.2f}  {label}"
        )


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
    per_sp = TICKS_PER_SETPOINT
    rows.append(("Autopilot.tick OFFBOARD, no noise", per_sp, bench_tick(GpsSpec(), tick_repeats)))
    rows.append(("Autopilot.tick OFFBOARD, GPS noise", per_sp, bench_tick(NOISY_GPS, tick_repeats)))

    print(
        f"\n{'what':36s}  {'calls/batch':>11}  {'batches':>7}  {'median us':>9}  {'p95 us':>7}  {'max Hz':>8}"
    )
    medians = {}
    for label, per_batch, values in rows:
        med, p95 = summarize(values)
        medians[label] = med
        print(f"{label:36s}  {per_batch:11d}  {len(values):7d}  {med:9.2f}  {p95:7.2f}  {1e6 / med:8.0f}")
    tick_us = medians["Autopilot.tick OFFBOARD, no noise"]
    print(
        f"\none vehicle at 400 Hz spends {tick_us * PHYSICS_RATE_HZ / 1e4:.1f} % of a core on ticks alone, "
        f"i.e. tick-bound real-time factor <= {1e6 / (tick_us * PHYSICS_RATE_HZ):.0f}"
    )

    profile_ticks(profile_n)
    print(
        f"\ntick_us {tick_us:.2f} physics_us {medians['quadcopter.step, manoeuvring']:.2f}"
        f" control_us {medians['CascadedPidController.update']:.2f}"
    )


if __name__ == "__main__":
    main()
