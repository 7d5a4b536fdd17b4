"""Shared fixtures: real SITL vehicle processes on free loopback ports; the test tiers' markers."""

from __future__ import annotations

import inspect
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager

import pytest
from pymavlink import mavutil

from gcs.sim.ports import free_udp_ports  # noqa: F401  (the tests import it from here)

os.environ.setdefault("MAVLINK20", "1")


# ---------------------------------------------------------------------------------------------
# Markers (pyproject.toml): the quick tier is `pytest -m "not sitl and not slow"`.
#
# sitl: the test starts SITL vehicle processes. Found from the code, so a new test is marked
# without a list to keep: it is an `integration` test, or it, a fixture it uses, or a helper of
# its module it calls (directly or through other helpers) constructs conftest's `Vehicle` /
# `running_vehicle` or runs `python -m sitl`.
# slow: starts no process but takes more than ~3.5 s (setup included), so that the quick tier
# stays under 2 minutes on the 2-core development machine: measured with `-m "not integration"
# --durations=0` under load 1.5-3.5, seconds in the comments. A name without [...] marks every
# parametrization of the test.

_STARTS_SITL = re.compile(r'(?<![\w.])(?:running_vehicle|Vehicle)\(|"-m",\s*"sitl"')

# test file -> test (with [...]: that parametrization only) -> seconds measured
SLOW_TESTS: dict[str, dict[str, float]] = {
    "test_zhao_missions.py": {
        "test_mission_meets_its_criteria_in_the_batch_simulator[zhao_ch5_wand_obstacle]": 36.0,
        "test_mission_meets_its_criteria_in_the_batch_simulator[central_mpc_vee10]": 7.7,
    },
    "test_batch_sim.py": {
        "test_a_fleet_of_mixed_controllers_and_airframes_flies_the_liao_mission": 14.1,
        # these two share the module's run of the Liao mission (whichever runs first pays it)
        "test_batch_flight_of_the_liao_mission_meets_its_criteria": 9.9,
        "test_uav2_sits_on_the_virtual_leader_when_the_reference_is_steady": 9.9,
    },
    "test_hold_mpc.py": {"test_wand_mission_holds_formation_and_avoids_the_obstacle": 4.8},
    "test_fixed_wing_6dof.py": {
        "test_sitl_mission_then_rtl_loiters_over_home_in_wind": 4.3,
        "test_sitl_launch_climb_out_to_100_m_loiter_and_glide_slope_landing": 3.9,
    },
    "test_fixed_wing_fleets.py": {
        "test_six_dof_planes_start_airborne_and_hold_the_pair_through_the_60_degree_turn_in_the_batch": 3.6,
    },
    "test_consensus.py": {
        # these share the module's 1000 s flight on the 6-DOF (whichever runs first pays it)
        "test_claim2_the_planner_orders_pitch_heading_and_airspeed_only": 33.5,
        "test_claim5_the_formation_holds_by_600_s_and_through_the_turns": 33.5,
        "test_claim6_the_laggard_chases_faster_than_v_ref_early_but_never_above_47": 33.5,
        "test_claim7_on_the_circle_the_outer_plane_flies_faster": 33.5,
        "test_claim8_every_turn_shows_a_transient_that_decays": 33.5,
        "test_claim9_in_the_second_lap_the_formation_tracks_the_circle": 33.5,
    },
    "test_sweep.py": {
        # a run killed at its 5 s timeout twice (retried once); batch runs, no SITL process
        "test_runs_that_raise_or_hang_are_retried_once_then_recorded_failed_and_the_sweep_goes_on": 12.3,
    },
    "test_cli.py": {
        "test_clock_and_speedup_values_that_make_no_sense_are_refused_with_the_accepted_ones": 3.9,
    },
    # batch flights of the five dmpc2022 missions, each flown once per module (whichever test
    # reads a flight first pays it: 2.4-6 s each, the limits test all five when run alone)
    "test_dmpc_relative.py": {
        "test_case1_distances_converge_after_about_the_papers_4_3_s": 3.0,
        "test_case2_converges_slower_than_case1_at_the_speed_its_radius_sets": 5.9,
        "test_case3_saturates_at_20_mps_its_tracking_error_grows_and_the_distances_still_converge": 2.9,
        "test_case4_the_same_algorithm_flies_eight_uavs": 5.9,
        "test_case1_with_quads_meets_its_criteria": 2.4,
        "test_one_qp_per_uav_every_step_for_200_steps_within_every_limit": 17.0,
    },
}

_sitl_callables: dict[str, set[str]] = {}


def _source(func) -> str:
    try:
        return inspect.getsource(func)
    except (OSError, TypeError):
        return ""


def _calls_any(source: str, names: set[str]) -> bool:
    return any(re.search(rf"(?<![\w.]){re.escape(n)}\(", source) for n in names)


def _module_sitl_callables(module) -> set[str]:
    """Names of the module's functions that start a SITL process, directly or via one another."""
    key = module.__name__
    if key not in _sitl_callables:
        sources = {
            name: _source(obj)
            for name, obj in vars(module).items()
            if inspect.isfunction(obj) and obj.__module__ == module.__name__
        }
        found = {name for name, src in sources.items() if _STARTS_SITL.search(src)}
        while True:
            more = {n for n, src in sources.items() if n not in found and _calls_any(src, found)}
            if not more:
                break
            found |= more
        _sitl_callables[key] = found
    return _sitl_callables[key]


def _starts_sitl(item) -> bool:
    if item.get_closest_marker("integration") is not None:
        return True
    helpers = _module_sitl_callables(item.module)
    sources = [_source(item.function)]
    for defs in item._fixtureinfo.name2fixturedefs.values():
        sources += [_source(d.func) for d in defs]
    return any(_STARTS_SITL.search(src) or _calls_any(src, helpers) for src in sources)


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        if not hasattr(item, "function"):
            continue
        if _starts_sitl(item):
            item.add_marker(pytest.mark.sitl)
        slow = SLOW_TESTS.get(os.path.basename(item.nodeid.split("::", 1)[0]), {})
        if item.originalname in slow or item.name in slow:
            item.add_marker(pytest.mark.slow)


def vehicle_processes_streaming_to(base_port: int, count: int = 1) -> list[int]:
    """Pids of SITL processes whose --out targets base_port .. base_port+count-1 (leak check)."""
    wanted = {f"127.0.0.1:{base_port + k}" for k in range(count)}
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                args = f.read().decode(errors="replace").split("\0")
            with open(f"/proc/{entry}/stat") as f:
                if f.read().split(") ", 1)[1].startswith("Z"):
                    continue  # exited, not yet reaped
        except OSError:
            continue
        # A process running several vehicles (sitl --fleet) lists their ports, comma-separated.
        if "sitl" in args and wanted & {part for a in args for part in a.split(",")}:
            pids.append(int(entry))
    return pids


class Vehicle:
    """One `python -m sitl` process and a pymavlink GCS connection to it."""

    def __init__(self, speedup: float = 1.0, sysid: int = 1, extra: list[str] | None = None) -> None:
        self.port = free_udp_ports(1)
        self.speedup = speedup
        self.sysid = sysid
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.port}", source_system=255, source_component=190, dialect="common"
        )
        argv = [
            sys.executable,
            "-m",
            "sitl",
            "--sysid",
            str(sysid),
            "--speedup",
            str(speedup),
            "--out",
            f"127.0.0.1:{self.port}",
        ] + (extra or [])
        if "--state-dir" not in argv:
            argv.append("--ephemeral")  # tests keep no parameter file or log unless they ask
        # Output to a file, not a pipe: a vehicle printing more than a pipe holds would block.
        self._log = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT, text=True)
        hb = self.conn.wait_heartbeat(timeout=20)
        if hb is None:
            self.close()
            raise RuntimeError("the vehicle sent no heartbeat within 20 s")
        self.conn.target_system, self.conn.target_component = sysid, 1

    def wall(self, sim_s: float) -> float:
        return sim_s / self.speedup

    def recv(self, kind, timeout_wall_s: float = 2.0, condition=None):
        deadline = time.monotonic() + timeout_wall_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(
                type=kind, blocking=True, timeout=max(0.0, deadline - time.monotonic())
            )
            if msg is not None and (condition is None or condition(msg)):
                return msg
        return None

    def command(self, command: int, *params: float, target: int | None = None, timeout_wall_s: float = 2.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid if target is None else target, 1, command, 0, *p)
        return self.recv("COMMAND_ACK", timeout_wall_s, lambda m: m.command == command)

    def wait_fix(self) -> None:
        if self.recv("SYS_STATUS", 30.0, lambda m: m.onboard_control_sensors_health & 0x10000000) is None:
            raise RuntimeError("no pre-arm OK within 30 s")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.conn.close()
        self._log.seek(0)
        out = self._log.read()
        self._log.close()
        return out


@contextmanager
def running_vehicle(**kw):
    v = Vehicle(**kw)
    try:
        yield v
    finally:
        v.close()


@pytest.fixture
def vehicle():
    with running_vehicle(speedup=4.0) as v:
        yield v


class OneMinusCosineGust:
    """A 1 m/s horizontal gust for the controller tests: 1-cosine ramp up over 1 s from t0, hold,
    1-cosine ramp down (vehicles.environment.DiscreteGust is the full 1-cosine shape)."""

    def __init__(self, t0_s=6.0, ramp_s=1.0, hold_s=3.0, speed_mps=1.0, direction=(0.6, 0.8, 0.0)):
        self.t0, self.ramp, self.hold, self.speed, self.direction = t0_s, ramp_s, hold_s, speed_mps, direction

    def at(self, t_s, altitude_m=0.0, airspeed_mps=0.0):
        t = t_s - self.t0
        if t <= 0.0 or t >= 2.0 * self.ramp + self.hold:
            k = 0.0
        elif t < self.ramp:
            k = 0.5 * (1.0 - math.cos(math.pi * t / self.ramp))
        elif t < self.ramp + self.hold:
            k = 1.0
        else:
            k = 0.5 * (1.0 + math.cos(math.pi * (t - self.ramp - self.hold) / self.ramp))
        return tuple(self.speed * k * d for d in self.direction)


def assert_tracks_in_gust(
    controller: str, name: str, reference, rms_bound_m: float, max_bound_m: float, final_bound_m: float,
    settle_s: float, duration_s: float = 15.0, max_tilt_rad: float | None = None,
):  # fmt: skip
    """Fly `reference` with `controller` (closed_loop.run_reference) through a OneMinusCosineGust and
    assert a finite run inside the given RMS / max / final position-error bounds (and tilt bound, if
    given). Returns the metrics for further asserts."""
    from vehicles.control.closed_loop import run_reference

    m = run_reference(controller, name, reference, duration_s, wind=OneMinusCosineGust(), settle_s=settle_s)
    assert m.finite
    assert m.rms_error_m < rms_bound_m
    assert m.max_error_m < max_bound_m
    assert m.final_error_m < final_bound_m
    if max_tilt_rad is not None:
        assert m.max_tilt_rad < max_tilt_rad
    return m


def finite_state(s) -> bool:
    """Every field of a vehicle state (position, velocity, attitude, body rates) is finite."""
    return all(
        math.isfinite(v) for v in (*s.position_ned_m, *s.velocity_ned_mps, *s.attitude_q, *s.body_rates_radps)
    )


def fly_yaw_step_after_rate_limit_change(ctrl, params, start_ned_m, yaw_rate_limit_radps: float = 1.0):
    """Hover `ctrl` at `start_ned_m` for 1 s, then assign FlightLimits(max_yaw_rate_radps=...) in
    flight and command a 2 rad yaw step; 6 s at 400 Hz. Returns (peak |yaw rate| in rad/s, final
    yaw in rad, whether every state stayed finite)."""
    from vehicles.control.closed_loop import hover_state
    from vehicles.control.euler_dynamics import euler_from_quat
    from vehicles.control.setpoint import FlightLimits, Setpoint
    from vehicles.environment import GpsSpec
    from vehicles.simulated_quad import SimulatedQuad

    ctrl.reset(0.0)
    sim = SimulatedQuad(params, hover_state(start_ned_m, params), gps=GpsSpec(fix_delay_s=0.0))
    peak_radps, finite = 0.0, True
    for k in range(int(6.0 * 400)):
        if k == 400:
            ctrl.limits = FlightLimits(max_yaw_rate_radps=yaw_rate_limit_radps)
        sim.fly(ctrl, Setpoint(position_ned_m=start_ned_m, yaw_rad=0.0 if k < 400 else 2.0), 1.0 / 400.0)
        s = sim.state
        peak_radps = max(peak_radps, abs(s.body_rates_radps[2]))
        finite = finite and finite_state(s)
    return peak_radps, euler_from_quat(sim.state.attitude_q)[2], finite
