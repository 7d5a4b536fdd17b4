"""Step cost of every vehicle model, onboard controller, wind and sensor model, and what dominates.

Run: .venv/bin/python benchmarks/bench_models.py [--quick]

Microseconds per call (median of repeated batches timed with perf_counter_ns; the machine's
other load moves single figures by 10-30 %, so compare rows of one run):
1. Quadcopter rigid body `vehicles.quadcopter.step`, per airframe (vehicles/airframes/), on
   states and rotor commands recorded from a PID hover-and-manoeuvre flight of that airframe.
2. Onboard controllers (vehicles/control/registry.py) on the Hummingbird flying the helix
   reference: `update` per call, calls per 400 Hz tick (inner_rate_hz / 400), and the whole
   `SimulatedQuad.fly` per 400 Hz tick (controller calls + physics sub-steps + navigation),
   which is what a vehicle pays per tick for its controller choice.
3. Planes per 400 Hz tick: the low-order model `fixed_wing.step`; the 6-DOF Aerosonde
   `SixDofPlaneModel.step` (rigid body every tick, NDI every 4th, as the SITL runs it), and the
   NDI update alone.
4. Wind `at()` (steady; Dryden + a gust) and the navigation step (ideal sensors; GPS 1 m / 3 m;
   GPS + the typical IMU, barometer and AHRS).
5. The whole autopilot tick of a SITL vehicle in flight (what the 400 Hz loop runs, MAVLink
   excluded): quad OFFBOARD on a moving velocity setpoint with each controller; plane low-order
   and 6-DOF in HOLD (loiter).
6. What dominates: cProfile of 4000 `fly` ticks per controller and 4000 6-DOF plane ticks, the
   top functions by own time.

Summary line: `tick_us pid X rfl Y nn_adaptive Z smc W plane_low_order A plane_6dof B` (section 5).
"""

from __future__ import annotations

import argparse
import cProfile
import math
import os
import platform
import pstats
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from mavproto.modes import FlightMode  # noqa: E402
from sitl.vehicle_process import VehicleConfig, build_autopilot  # noqa: E402
from vehicles import fixed_wing, fixed_wing_6dof, fixed_wing_airframe, quadcopter  # noqa: E402
from vehicles.control.closed_loop import hover_state  # noqa: E402
from vehicles.control.fixed_wing_ndi import FixedWingNdi  # noqa: E402
from vehicles.control.references import helix_reference  # noqa: E402
from vehicles.control.registry import CONTROLLERS, make_controller  # noqa: E402
from vehicles.control.setpoint import Setpoint  # noqa: E402
from vehicles.environment import DiscreteGust, GpsSpec, SteadyWind, build_wind  # noqa: E402
from vehicles.fixed_wing import FixedWingCommand  # noqa: E402
from vehicles.onboard_navigation import OnboardNavigation  # noqa: E402
from vehicles.quad_airframes import available_quad_airframes, load_quad_airframe  # noqa: E402
from vehicles.sensors import SensorSpec  # noqa: E402
from vehicles.simulated_plane import SixDofPlaneModel  # noqa: E402
from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad  # noqa: E402

DT_S = 1.0 / PHYSICS_RATE_HZ
START = (0.0, 0.0, -10.0)


def timed(fn, calls: int, repeats: int) -> float:
    """Median µs per call of `fn(i)` over `repeats` batches of `calls`."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for i in range(calls):
            fn(i)
        out.append((time.perf_counter_ns() - t0) / calls / 1000.0)
    return statistics.median(out)


def row(label: str, us: float, extra: str = "") -> None:
    print(f"| {label:52s} | {us:8.2f} | {extra}")


# ------------------------------------------------------------------------------ 1. rigid body
def bench_quad_physics(calls: int, repeats: int) -> None:
    print("\n### 1. Quadcopter rigid body, µs per `quadcopter.step`\n")
    print("| airframe | µs/call | notes")
    print("|---|---:|---")
    for name in available_quad_airframes():
        spec = load_quad_airframe(name)
        p = spec.params
        sim = SimulatedQuad(p, hover_state(START, p), gps=GpsSpec(fix_delay_s=0.0))
        ctrl = make_controller("pid", p)
        ref = helix_reference(START)
        inputs = []
        for k in range(calls):
            state = sim.state
            out = sim.fly(ctrl, ref(k * DT_S), DT_S)
            inputs.append((state, out.rotor_cmd_rpm))
        wind = (1.0, 0.5, 0.0)
        us = timed(
            lambda i, x=inputs, w=wind, p=p: quadcopter.step(x[i][0], x[i][1], w, DT_S, p), calls, repeats
        )
        ge = "ground effect on" if p.ground_effect_enabled else "ground effect off"
        row(name, us, f"{p.mass_kg:g} kg, {ge}")


# ------------------------------------------------------------------------------ 2. controllers
def bench_controllers(calls: int, repeats: int) -> dict[str, float]:
    print("\n### 2. Onboard controllers (Hummingbird, helix reference)\n")
    print("| controller | µs/update | calls/tick, µs per 400 Hz tick of SimulatedQuad.fly")
    print("|---|---:|---")
    p = load_quad_airframe("hummingbird").params
    fly_us = {}
    for name in CONTROLLERS:
        ctrl = make_controller(name, p)
        ref = helix_reference(START)
        # Record the controller's inputs at its own rate, then replay them.
        sim = SimulatedQuad(p, hover_state(START, p), gps=GpsSpec(fix_delay_s=0.0))
        period = 1.0 / ctrl.inner_rate_hz
        inputs = []
        n_calls = int(calls * ctrl.inner_rate_hz / PHYSICS_RATE_HZ)
        for k in range(n_calls):
            est = sim.estimate()
            sp = ref(k * period)
            inputs.append(
                (est.position_ned_m, est.velocity_ned_mps, est.attitude_q, est.body_rates_radps, sp)
            )
            out = ctrl.update(*inputs[-1], period)
            sim.advance(out.rotor_cmd_rpm, period)
        replay = make_controller(name, p)
        replay.reset(0.0)
        upd = replay.update
        us_update = timed(lambda i, u=upd, x=inputs, h=period: u(*x[i], h), n_calls, repeats)
        # Whole fly tick: fresh vehicle and controller per repeat so the flight is the same.
        per_tick = []
        for _ in range(repeats):
            sim = SimulatedQuad(p, hover_state(START, p), gps=GpsSpec(fix_delay_s=0.0))
            c = make_controller(name, p)
            c.reset(0.0)
            sps = [ref(k * DT_S) for k in range(calls)]
            t0 = time.perf_counter_ns()
            for k in range(calls):
                sim.fly(c, sps[k], DT_S)
            per_tick.append((time.perf_counter_ns() - t0) / calls / 1000.0)
        fly_us[name] = statistics.median(per_tick)
        ratio = ctrl.inner_rate_hz / PHYSICS_RATE_HZ
        row(
            name,
            us_update,
            f"{ratio:.2f} calls/tick ({ctrl.inner_rate_hz:g} Hz), fly {fly_us[name]:.2f} µs/tick",
        )
    return fly_us


# ------------------------------------------------------------------------------ 3. planes
def bench_planes(calls: int, repeats: int) -> None:
    print("\n### 3. Planes, µs per 400 Hz tick\n")
    print("| model | µs/tick | notes")
    print("|---|---:|---")
    low = fixed_wing.FixedWingParams()
    state = fixed_wing.state_in_flight((0.0, 0.0, -100.0), 0.0, 15.0, low)
    cmds = [FixedWingCommand(15.0, 0.3 * math.sin(0.01 * i), 0.5 * math.cos(0.01 * i)) for i in range(calls)]
    states = []
    for i in range(calls):
        states.append(state)
        state = fixed_wing.step(state, cmds[i], (1.0, 2.0, 0.0), DT_S, low)
    row(
        "low-order (Zhao 2012 ch. 3)",
        timed(lambda i: fixed_wing.step(states[i], cmds[i], (1.0, 2.0, 0.0), DT_S, low), calls, repeats),
    )

    airframe = fixed_wing_airframe.load_airframe()
    perf = fixed_wing_airframe.performance_params(airframe)
    cmds = [FixedWingCommand(39.0, 0.3 * math.sin(0.01 * i), 1.0 * math.cos(0.01 * i)) for i in range(calls)]
    model = SixDofPlaneModel(airframe)
    s = fixed_wing_6dof.state_in_flight((0.0, 0.0, -300.0), 0.0, 39.0, airframe)
    states = []
    for i in range(calls):
        states.append(s)
        s = model.step(s, cmds[i], (1.0, 2.0, 0.0), DT_S, perf)
    fresh = SixDofPlaneModel(airframe)
    row(
        "6-DOF Aerosonde + NDI (NDI every 4th tick)",
        timed(lambda i: fresh.step(states[i], cmds[i], (1.0, 2.0, 0.0), DT_S, perf), calls, repeats),
    )
    controls = model.controls
    row(
        "6-DOF rigid body alone",
        timed(
            lambda i: fixed_wing_6dof.step(states[i], controls, (1.0, 2.0, 0.0), DT_S, airframe),
            calls,
            repeats,
        ),
    )
    ndi = FixedWingNdi(airframe)
    row(
        "NDI update alone (per call)",
        timed(lambda i: ndi.update(states[i], cmds[i], perf, 4 * DT_S), calls, repeats),
    )


# ------------------------------------------------------------------------------ 4. environment
def bench_environment(calls: int, repeats: int) -> None:
    print("\n### 4. Wind and navigation, µs per physics step\n")
    print("| model | µs/call |")
    print("|---|---:|")
    steady = SteadyWind((2.0, 1.0, 0.0))
    row("SteadyWind.at", timed(lambda i: steady.at(i * DT_S, 10.0, 3.0), calls, repeats))
    field = build_wind((2.0, 1.0, 0.0), "light", (DiscreteGust((0.0, 1.0, 0.0), 1.0, 2.0, 5.0),), seed=1)
    clock = [0.0]

    def wind_call(i):
        clock[0] += DT_S
        field.at(clock[0], 10.0, 3.0)

    row("Dryden (light) + a 1-cosine gust, WindField.at", timed(wind_call, calls, repeats))
    p = load_quad_airframe("hummingbird").params
    for label, gps, sensors in (
        ("navigation step, ideal sensors", GpsSpec(fix_delay_s=0.0), None),
        ("navigation step, GPS 1 m / 3 m", GpsSpec(1.0, 3.0, 0.1, fix_delay_s=0.0), None),
        (
            "navigation step, GPS + typical IMU/baro/AHRS",
            GpsSpec(1.0, 3.0, 0.1, fix_delay_s=0.0),
            SensorSpec.typical(),
        ),
    ):
        state = hover_state(START, p)
        nav = OnboardNavigation(gps, 1, state, sensors)
        tick = [0.0]

        def nav_call(i, nav=nav, state=state, tick=tick):
            tick[0] += DT_S
            nav.step(state, state, tick[0], DT_S)
            nav.estimate(state)

        row(label, timed(nav_call, calls, repeats))


# ------------------------------------------------------------------------------ 5. autopilot tick
def airborne(cfg: VehicleConfig):
    ap = build_autopilot(cfg)
    while ap.t_s < 3.1:
        ap.tick()
    if ap.arm() != 0:
        raise RuntimeError(f"arming refused: {list(ap.status_texts)}")
    if cfg.vehicle == "plane":
        ap.params.set("MIS_TAKEOFF_ALT", 60.0)
        result = ap.request_mode(FlightMode.TAKEOFF)
    else:
        result = ap.takeoff(ap.home.alt_m + 5.0)
    if result != 0:
        raise RuntimeError(f"takeoff refused: {list(ap.status_texts)}")
    deadline = ap.t_s + 120.0
    while ap.mode is FlightMode.TAKEOFF and ap.t_s < deadline:
        ap.tick()
    if ap.landed:
        raise RuntimeError("the benchmark vehicle did not take off")
    return ap


def bench_autopilot(ticks: int, repeats: int) -> dict[str, float]:
    print("\n### 5. Whole autopilot tick in flight (SITL 400 Hz loop without MAVLink), µs per tick\n")
    print("| vehicle | µs/tick | what it flies")
    print("|---|---:|---")
    results = {}
    for name in CONTROLLERS:
        per = []
        for _ in range(repeats):
            ap = airborne(VehicleConfig(sysid=1, controller=name))
            for _ in range(5):
                ap.set_offboard_setpoint(Setpoint(velocity_ned_mps=(2.0, 0.0, 0.0), yaw_rate_radps=0.2))
                for _ in range(40):
                    ap.tick()
            ap.request_mode(FlightMode.OFFBOARD)
            t0 = time.perf_counter_ns()
            for k in range(ticks):
                if k % 40 == 0:
                    t = ap.t_s
                    ap.set_offboard_setpoint(
                        Setpoint(velocity_ned_mps=(2.0 * math.cos(0.4 * t), 2.0 * math.sin(0.4 * t), 0.0))
                    )
                ap.tick()
            per.append((time.perf_counter_ns() - t0) / ticks / 1000.0)
        results[name] = statistics.median(per)
        row(f"quad, controller {name}", results[name], "OFFBOARD, 2 m/s circle at 10 Hz setpoints")
    for model in ("low_order", "6dof"):
        per = []
        for _ in range(repeats):
            ap = airborne(VehicleConfig(sysid=1, vehicle="plane", plane_model=model))
            t0 = time.perf_counter_ns()
            for _ in range(ticks):
                ap.tick()
            per.append((time.perf_counter_ns() - t0) / ticks / 1000.0)
        results[f"plane_{model}"] = statistics.median(per)
        row(f"plane, {model}", results[f"plane_{model}"], "HOLD: loiter after takeoff")
    return results


# ------------------------------------------------------------------------------ 6. profiles
def profile(label: str, fn, top: int = 5) -> None:
    prof = cProfile.Profile()
    prof.enable()
    fn()
    prof.disable()
    stats = pstats.Stats(prof)
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)
    total = sum(v[2] for _, v in rows) or 1.0
    parts = []
    for (file, _line, func), (_cc, _nc, tt, _ct, _callers) in rows[:top]:
        parts.append(f"{func} ({os.path.basename(file)}) {100 * tt / total:.0f} %")
    print(f"- **{label}**: " + ", ".join(parts))


def bench_profiles(ticks: int) -> None:
    print("\n### 6. What dominates (cProfile own time, share of the run)\n")
    p = load_quad_airframe("hummingbird").params
    for name in CONTROLLERS:
        sim = SimulatedQuad(p, hover_state(START, p), gps=GpsSpec(fix_delay_s=0.0))
        c = make_controller(name, p)
        ref = helix_reference(START)

        def run(sim=sim, c=c, ref=ref):
            for k in range(ticks):
                sim.fly(c, ref(k * DT_S), DT_S)

        profile(f"quad fly tick, {name}", run)
    airframe = fixed_wing_airframe.load_airframe()
    perf = fixed_wing_airframe.performance_params(airframe)
    model = SixDofPlaneModel(airframe)
    state = [fixed_wing_6dof.state_in_flight((0.0, 0.0, -300.0), 0.0, 39.0, airframe)]

    def plane():
        for _ in range(ticks):
            state[0] = model.step(state[0], FixedWingCommand(39.0, 0.2, 0.5), (1.0, 2.0, 0.0), DT_S, perf)

    profile("6-DOF plane tick", plane)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer calls and repeats")
    args = ap.parse_args()
    calls, repeats, ticks = (2000, 3, 2000) if args.quick else (8000, 7, 8000)
    print(
        f"# Model and controller step cost ({platform.python_implementation()} {platform.python_version()}, "
        f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f})"
    )
    bench_quad_physics(calls, repeats)
    bench_controllers(calls, repeats)
    bench_planes(calls, repeats)
    bench_environment(calls, repeats)
    results = bench_autopilot(ticks, max(1, repeats // 2))
    bench_profiles(min(ticks, 4000))
    print()
    print("tick_us " + " ".join(f"{k} {v:.1f}" for k, v in results.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
