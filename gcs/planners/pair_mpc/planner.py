"""Leader-wingman pair MPC of Zhao 2012 ch. 3 as a formation planner: the Planner adapter.

Method note: docs/methods/zhao2012_mpc_ch1-4.md section 2 (the pair, its MPC) and its
"Implementation notes: how pair_mpc got here". The GCS commands the leader (speed and heading);
each wingman's MPC (mpc.py, on the model of model.py) treats those commands as measured
disturbances (thesis Fig. 3.2) and keeps the wingman at its nominal separation from the leader.
- The leader is reference.groups[0].leader_id (else the first vehicle). It gets its commands as
  a velocity setpoint: reference.leader_speed_mps along reference.leader_yaw_rad (a plane given
  velocity only flies course and speed), plus a vertical velocity holding the altitude of
  reference.leader_position_ned_m (P gain 0.5 1/s on our plane's 1 s climb lag: damping ratio
  0.71; limited to 2 m/s, PX4's FW_T_SINK_R_SP; project choices).
- Every other vehicle is a wingman of the leader (geometry.py: its measurement and nominal
  separation); its command V_Wc along psi_Wc goes out the same way, at the leader's altitude
  plus its slot's down offset. When its MPC gives no plan it flies fallbacks.py.
- last_info.predicted_ned_m: the leader's path under its autopilot model and commands; each
  wingman's, the leader's minus the predicted separation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.planners.base import (
    FormationReference,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.pair_mpc.config import PairMpcConfig
from gcs.planners.pair_mpc.fallbacks import FALLBACKS, Command, fallback_command
from gcs.planners.pair_mpc.geometry import (
    MIN_COURSE_SPEED_MPS,
    nominal_separation,
    pair_measurement,
    predict_leader_path,
    wingman_path,
)
from gcs.planners.pair_mpc.mpc import PairMeasurement, PairMpc, PairMpcSolution

ALTITUDE_GAIN_PER_S = 0.5  # altitude-hold P term (module docstring)
MAX_VERTICAL_SPEED_MPS = 2.0


class _Wingman:
    """Per-wingman memory: its MPC (for the current linearisation), last command and plan."""

    __slots__ = ("mpc", "key", "command", "plan", "plan_index")

    def __init__(self) -> None:
        self.mpc: PairMpc | None = None
        self.key: tuple[float, float, float] | None = None
        self.command: Command | None = None  # (V_Wc, psi_Wc) last sent
        self.plan: np.ndarray | None = None  # absolute commands of the last good plan (Nu, 2)
        self.plan_index = 0  # next unused move of that plan


@dataclass(frozen=True, slots=True)
class _Leader:
    """This step's leader: its commands (V_Lc, psi_Lc), whether they can be flown (finite, V_Lc
    > 0), the altitude it holds (NaN: unknown) and its observation (None: link lost)."""

    id: str
    command: Command
    usable: bool
    target_down_m: float
    observation: VehicleObservation | None


@dataclass(slots=True)
class _StepLog:
    """What one step gathers for last_info."""

    solve_ms: float = 0.0
    extra: dict[str, dict[str, Any]] = field(default_factory=dict)
    predicted: dict[str, np.ndarray] = field(default_factory=dict)
    fallbacks: dict[str, str] = field(default_factory=dict)


def altitude_velocity(target_down_m: float, down_m: float) -> float:
    vd = ALTITUDE_GAIN_PER_S * (target_down_m - down_m)
    return min(max(vd, -MAX_VERTICAL_SPEED_MPS), MAX_VERTICAL_SPEED_MPS)


def vertical_velocity(obs: VehicleObservation | None, target_down_m: float) -> float:
    """The altitude hold's vertical velocity; 0 (level flight) when no altitude is known."""
    if obs is None or not math.isfinite(target_down_m) or not _finite(obs.position_ned_m):
        return 0.0
    return altitude_velocity(target_down_m, float(obs.position_ned_m[2]))


def course_setpoint(command: Command, vertical_mps: float) -> SetpointCommand:
    """Speed along heading, horizontally, and the vertical velocity: what a plane flies."""
    speed, heading = command
    return SetpointCommand(
        velocity_ned_mps=np.array([speed * math.cos(heading), speed * math.sin(heading), vertical_mps])
    )


def fly_on(obs: VehicleObservation | None) -> SetpointCommand | None:
    """Its own horizontal velocity, level: for a vehicle with nothing else to fly (None: unknown)."""
    if obs is None or not _finite(obs.velocity_ned_mps):
        return None
    v = np.asarray(obs.velocity_ned_mps, float)
    return SetpointCommand(velocity_ned_mps=np.array([v[0], v[1], 0.0]))


def _finite(v: Any) -> bool:
    return v is not None and bool(np.all(np.isfinite(np.asarray(v, dtype=float))))


class PairMpcPlanner(Planner):
    """Leader + wingmen, each wingman with its own pair MPC on its leader (Zhao 2012 Fig. 3.2).

    The context gives the fleet's ids; the pair model is the config's (its time constants and
    speed envelope: PairMpcConfig's docstring says why not the airframe model's).
    """

    Config = PairMpcConfig
    FALLBACKS = FALLBACKS

    def __init__(self, context: PlannerContext, config: PairMpcConfig) -> None:
        if not context.vehicles:
            raise ValueError("pair_mpc needs at least one vehicle")
        self.vehicle_ids = context.vehicle_ids
        self.config = config
        self.rate_hz = float(config.rate_hz)
        self._wingmen: dict[str, _Wingman] = {}
        self._leader_command: SetpointCommand | None = None
        self.last_info = PlannerStepInfo()

    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        leader = self._leader(reference, observations)
        commands: dict[str, SetpointCommand] = {}
        log = _StepLog()
        leader_path = self._command_leader(leader, commands, log)
        for vid in self.vehicle_ids:
            if vid != leader.id:
                self._command_wingman(
                    vid, observations.get(vid), leader, reference, leader_path, commands, log
                )
        self._hold_leader_if_unusable(leader, commands, log)
        self.last_info = PlannerStepInfo(
            solve_ms=log.solve_ms, extra=log.extra, predicted_ned_m=log.predicted, fallbacks=log.fallbacks
        )
        return commands

    # -- the leader ----------------------------------------------------------------------------

    def _leader(self, reference: FormationReference, observations: dict[str, VehicleObservation]) -> _Leader:
        groups = getattr(reference, "groups", None) or ()
        if groups and groups[0].leader_id is not None:
            leader_id = groups[0].leader_id
        else:
            leader_id = self.vehicle_ids[0]  # no vehicle leader named: the first vehicle leads
        v_lc = float(getattr(reference, "leader_speed_mps", math.nan))
        psi_lc = float(reference.leader_yaw_rad)
        usable = math.isfinite(v_lc) and math.isfinite(psi_lc) and v_lc > 0
        lpos = getattr(reference, "leader_position_ned_m", None)
        target_down = float(lpos[2]) if lpos is not None and _finite(lpos) else math.nan
        return _Leader(leader_id, (v_lc, psi_lc), usable, target_down, observations.get(leader_id))

    def _command_leader(
        self, leader: _Leader, commands: dict[str, SetpointCommand], log: _StepLog
    ) -> np.ndarray | None:
        """Its commands, straight to it (the thesis's leader obeys the GCS unconstrained); returns
        its predicted path (None: commands unusable, or no usable observation)."""
        if not leader.usable:
            return None
        obs = leader.observation
        commands[leader.id] = course_setpoint(leader.command, vertical_velocity(obs, leader.target_down_m))
        if obs is None or not (_finite(obs.position_ned_m) and _finite(obs.velocity_ned_mps)):
            return None
        lv = np.asarray(obs.velocity_ned_mps, float)
        speed = math.hypot(lv[0], lv[1])
        course = math.atan2(lv[1], lv[0]) if speed >= MIN_COURSE_SPEED_MPS else leader.command[1]
        path = predict_leader_path(obs.position_ned_m, speed, course, leader.command, self.config)
        log.predicted[leader.id] = path
        return path

    def _hold_leader_if_unusable(
        self, leader: _Leader, commands: dict[str, SetpointCommand], log: _StepLog
    ) -> None:
        """The leader when its commands are unusable: hold what it was last told (or fly on)."""
        if leader.id in commands:
            self._leader_command = commands[leader.id]
            return
        log.fallbacks[leader.id] = "hold"
        held = self._leader_command if self._leader_command is not None else fly_on(leader.observation)
        if held is not None:
            commands[leader.id] = held

    # -- a wingman -----------------------------------------------------------------------------

    def _command_wingman(
        self,
        vid: str,
        obs: VehicleObservation | None,
        leader: _Leader,
        reference: FormationReference,
        leader_path: np.ndarray | None,
        commands: dict[str, SetpointCommand],
        log: _StepLog,
    ) -> None:
        w = self._wingmen.setdefault(vid, _Wingman())
        nominal = nominal_separation(reference, vid, leader.id)
        meas = None
        if obs is not None and leader.observation is not None:
            meas = pair_measurement(obs, leader.observation)
        if w.command is None and meas is not None:
            w.command = (meas.wing_speed_mps, meas.wing_heading_rad)  # u(k-1) at start: what it flies
        sol = self._solve(w, meas, nominal, leader)
        if sol is not None:
            log.solve_ms += sol.solve_ms
        status = "no measurement" if sol is None else sol.status
        new_cmd: Command | None
        if sol is not None and sol.ok and sol.commands is not None and meas is not None:
            w.plan, w.plan_index = sol.commands, 1
            new_cmd = (float(sol.commands[0, 0]), float(sol.commands[0, 1]))
            log.extra[vid] = {
                "cost": sol.cost,
                "status": status,
                "x_m": meas.x_m,
                "y_m": meas.y_m,
                "released": sol.released,
            }
        else:
            new_cmd, kind = fallback_command(
                w.plan, w.plan_index, w.command, leader.command, leader.usable, self.config
            )
            if kind == "previous_plan":
                w.plan_index += 1
            log.fallbacks[vid] = kind
            log.extra[vid] = {"status": status}
        if new_cmd is None:
            # Nothing ever known for this vehicle and no leader command: no course to give.
            # Fly on as it flies (its own velocity), if that is known.
            flown = fly_on(obs)
            if flown is not None:
                commands[vid] = flown
            return
        w.command = new_cmd
        target = leader.target_down_m + nominal[2] if nominal is not None else leader.target_down_m
        commands[vid] = course_setpoint(new_cmd, vertical_velocity(obs, target))
        if (
            sol is not None
            and sol.ok
            and sol.predicted is not None
            and leader_path is not None
            and obs is not None
        ):
            log.predicted[vid] = wingman_path(leader_path, obs, sol.predicted)

    def _solve(
        self,
        w: _Wingman,
        meas: PairMeasurement | None,
        nominal: tuple[float, float, float] | None,
        leader: _Leader,
    ) -> PairMpcSolution | None:
        """The wingman's MPC solve; None when there is nothing to solve (no measurement, no slot,
        unusable leader commands, no previous command)."""
        if meas is None or nominal is None or not leader.usable or w.command is None:
            return None
        try:
            mpc = self._mpc_for(w, leader.command[0], nominal[0], nominal[1])
            return mpc.solve(meas, w.command, leader.command)
        except ValueError as err:  # e.g. a non-finite slot: no model, fall back
            return PairMpcSolution(False, f"model: {err}", 0.0)

    def _mpc_for(self, w: _Wingman, speed: float, x_bar: float, y_bar: float) -> PairMpc:
        key = (round(speed, 9), round(x_bar, 9), round(y_bar, 9))
        if w.mpc is None or w.key != key:
            w.mpc = PairMpc(self.config, speed, x_bar, y_bar)  # rebuilt only on a new linearisation
            w.key = key
            w.plan = None
        return w.mpc
