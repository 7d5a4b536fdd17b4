"""Chen & Deng 2023 leader-follower formation: the sliding mode at the formation loop.

Method note: docs/methods/chen2023_leader_follower.md, section 9 (the mapping of the paper's
attitude-channel law onto the formation loop, the identified model, the choices).

The ground station commands the leader along the mission's reference (its trajectory, or its
waypoints): position + velocity + acceleration setpoints its onboard controller tracks. Each
follower's slot is the leader's position plus the slot offset (slots_m of the follower minus the
leader's), fixed in NED while the leader's heading is 0 (the formation turns with a `heading`
schedule); navigation information is shared (the paper assumes communication), so the follower's
law sees the leader's estimated position and velocity and the leader's reference acceleration.
The law (laws.py) returns an acceleration setpoint per axis; the follower is sent that and the
leader's heading. A silent leader: its reference stands in for it (its last plan), so the
followers keep flying the path.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from gcs.planners.base import (
    FormationReference,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.leader_follower_smc.config import LeaderFollowerSmcConfig
from gcs.planners.leader_follower_smc.laws import GRAVITY_MPS2, FollowerLaw, FollowerLimits, make_law
from gcs.planners.leader_follower_smc.model import AxisModel, airframe_models, identify_axis
from vehicles.control.setpoint import FlightLimits
from vehicles.quadcopter import QuadParams

_DEFAULT_LIMITS = FlightLimits()


@functools.cache
def identified_models(params: QuadParams) -> tuple[AxisModel, AxisModel]:
    """(horizontal, vertical) models identified on the airframe under the onboard PID (model.py)."""
    xy, z = identify_axis(params, "pid", 0), identify_axis(params, "pid", 2)
    return AxisModel(xy.mn, xy.kd_per_s), AxisModel(z.mn, z.kd_per_s)


class LeaderFollowerSmcPlanner(Planner):
    Config = LeaderFollowerSmcConfig
    FALLBACKS = ()  # closed-form laws: nothing to fall back from

    def __init__(self, context: PlannerContext, config: LeaderFollowerSmcConfig) -> None:
        self.context = context
        self.config = config
        self.rate_hz = float(config.rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        self.last_info = PlannerStepInfo()
        self._models: dict[str, tuple[AxisModel, AxisModel]] = {}
        self._laws: dict[str, FollowerLaw] = {}

    def prepare(self) -> None:
        """The identification (the paper's feature model) of every airframe in the fleet."""
        for spec in self.context.vehicles:
            self._model_of(spec.id)

    def _model_of(self, vehicle_id: str) -> tuple[AxisModel, AxisModel]:
        if vehicle_id not in self._models:
            params = self.context.vehicle(vehicle_id).model
            cfg = self.config
            if cfg.nominal_model == "identified":
                self._models[vehicle_id] = identified_models(params)
            else:
                self._models[vehicle_id] = airframe_models(params)
        return self._models[vehicle_id]

    def _limits_of(self, vehicle_id: str) -> FollowerLimits:
        lim = self.context.vehicle(vehicle_id).limits
        cfg = self.config
        speed = cfg.max_speed_mps or lim.max_speed_mps or _DEFAULT_LIMITS.max_speed_xy_mps
        if lim.max_speed_mps is not None:
            speed = min(speed, lim.max_speed_mps)
        tilt = lim.max_tilt_rad if lim.max_tilt_rad is not None else _DEFAULT_LIMITS.max_tilt_rad
        return FollowerLimits(
            speed, cfg.max_vertical_speed_mps, GRAVITY_MPS2 * math.tan(tilt), cfg.max_vertical_accel_mps2
        )

    def _law_of(self, vehicle_id: str) -> FollowerLaw:
        if vehicle_id not in self._laws:
            self._laws[vehicle_id] = make_law(
                self.config, self._model_of(vehicle_id), self._limits_of(vehicle_id)
            )
        return self._laws[vehicle_id]

    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        t0 = time.perf_counter()
        out: dict[str, SetpointCommand] = {}
        extra: dict = {}
        yaw = reference.leader_yaw_rad
        a_ref = np.asarray(reference.leader_acceleration_ned_mps2, float)
        for group in reference.groups:
            leader = group.leader_id
            target = np.asarray(group.target_ned_m, float)
            v_ref = np.asarray(reference.leader_velocity_ned_mps, float)
            if leader is not None and leader in observations:
                out[leader] = SetpointCommand(
                    position_ned_m=target.copy(), velocity_ned_mps=v_ref.copy(),
                    acceleration_ned_mps2=a_ref.copy(), yaw_rad=yaw,
                )  # fmt: skip
            seen = observations.get(leader) if leader is not None else None
            p_leader = seen.position_ned_m if seen is not None else target
            v_leader = seen.velocity_ned_mps if seen is not None else v_ref
            base = reference.slots_ned_m[leader] if leader is not None else reference.leader_slot_ned_m
            for vid in group.member_ids:
                if vid == leader or vid not in observations:
                    continue
                obs = observations[vid]
                offset = np.asarray(reference.slots_ned_m[vid], float) - np.asarray(base, float)
                e1 = np.asarray(obs.position_ned_m, float) - (np.asarray(p_leader, float) + offset)
                law = self._law_of(vid)
                u = law.command(
                    e1, np.asarray(obs.velocity_ned_mps, float), np.asarray(v_leader, float), a_ref, self.dt_s
                )
                out[vid] = SetpointCommand(acceleration_ned_mps2=u, yaw_rad=yaw)
                extra[vid] = {
                    "s": law.s.tolist(),
                    "rho_hat_mps2": law.rho_hat.tolist(),
                    "limited": law.limited,
                }
        self.last_info = PlannerStepInfo((time.perf_counter() - t0) * 1e3, extra)
        return out
