"""reach_mpc: Zhao 2012 chapter 6 (docs/methods/zhao2012_ch6_reach.md).

Every solve (Fig. 6.6): the safe envelope from the current state (reachability.py, steps 1-4),
the angle bounds scaled by it (6.17), the attitude MPC (mpc.py, step 5), and the output
reduced by the PCH correction of the vehicle's reported hedge (6.17)-(6.18):
eta_out = eta_mpc - v_h / w_rm^2, the angle offset at which nn_adaptive's reference model
(bandwidth w_rm) balances the acceleration the actuators did not deliver. The output is an
attitude target (roll, pitch, yaw = the leader's heading, collective thrust), flown by the
vehicle's nn_adaptive loop (SET_ATTITUDE_TARGET). The vehicle reports no attitude, so the
MPC's initial pitch and roll are its own model's prediction of the commands it sent (an
open-loop observer, project choice). Fallbacks: "reach_failed" (the envelope failed: nominal
bounds, the solve goes on), "previous_plan" (the QP failed: the last plan's next input),
"hold" (nothing to fly: hold the position).
"""

from __future__ import annotations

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
from gcs.planners.reach_mpc.config import ReachMpcConfig
from gcs.planners.reach_mpc.model import ANG, G_MPS2, NX
from gcs.planners.reach_mpc.mpc import AttitudeMpc
from gcs.planners.reach_mpc.reachability import ReachabilityEnvelope, ReachFailure


class ReachMpcPlanner(Planner):
    Config = ReachMpcConfig
    FALLBACKS = ("reach_failed", "previous_plan", "hold")
    # PCH reads the hedge every step: the GCS keeps CTRL_SAT / PCH_HEDGE at 10 Hz (gcs/runner.py).
    READS_CONTROLLER_REPORTS = True

    def __init__(self, context: PlannerContext, config: ReachMpcConfig) -> None:
        self.context, self.config = context, config
        self.rate_hz = config.rate_hz
        self.last_info = PlannerStepInfo()
        self.vehicle_ids = context.vehicle_ids
        self._mpc: dict[str, AttitudeMpc] = {}
        self._mass: dict[str, float] = {}
        self._max_thrust: dict[str, float] = {}
        for v in context.vehicles:
            m = float(v.model.mass_kg)
            t_max = 4.0 * float(v.model.rotor_max_thrust_n)
            self._mass[v.id] = m
            self._max_thrust[v.id] = t_max
            bounds = (
                config.thrust_min_fraction * t_max / m - G_MPS2,
                config.thrust_max_fraction * t_max / m - G_MPS2,
            )
            self._mpc[v.id] = AttitudeMpc(config, bounds)
        self.envelope = ReachabilityEnvelope(
            config.attitude_lag_s, config.step_s, config.reach_steps, config.max_speed_mps,
            config.max_tilt_rad, config.tilt_sum_max_rad,
        )  # fmt: skip
        self._angles = {vid: np.zeros(2) for vid in self.vehicle_ids}
        self._plan: dict[str, tuple[float, np.ndarray]] = {}  # t_s, (H, 3) inputs
        self.last_bounds: dict[str, tuple[float, float]] = {}

    def step(
        self, t_s: float, observations: dict[str, VehicleObservation], reference: FormationReference
    ) -> dict[str, SetpointCommand]:
        t0 = time.perf_counter()
        info = PlannerStepInfo()
        out: dict[str, SetpointCommand] = {}
        reach_ms = 0.0
        for vid in self.vehicle_ids:
            obs = observations.get(vid)
            if obs is None:
                continue
            slot = reference.slots_ned_m.get(vid)
            pos, vel = np.asarray(obs.position_ned_m, float), np.asarray(obs.velocity_ned_mps, float)
            if slot is None or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
                info.fallbacks[vid] = "hold"
                if np.all(np.isfinite(pos)):
                    out[vid] = SetpointCommand(position_ned_m=pos, yaw_rad=reference.leader_yaw_rad)
                continue
            offset = np.asarray(slot, float) - np.asarray(reference.leader_slot_ned_m, float)
            measured = np.asarray(obs.roll_pitch_rad, float)[::-1]  # (pitch, roll), the model's order
            angles = measured if np.all(np.isfinite(measured)) else self._angles[vid]
            x0 = np.concatenate([pos, vel, angles])
            b_pitch = b_roll = self.config.max_tilt_rad
            if self.config.reachability:
                r0 = time.perf_counter()
                try:
                    env = self.envelope.envelope(x0[[3, 4, 6, 7]])
                    b_pitch, b_roll = b_pitch * env.scale[0], b_roll * env.scale[1]
                except ReachFailure as err:
                    info.fallbacks[vid] = "reach_failed"
                    info.extra.setdefault("reach_failures", {})[vid] = str(err)
                reach_ms += (time.perf_counter() - r0) * 1e3
            self.last_bounds[vid] = (b_pitch, b_roll)
            refs = self._references(reference, offset)
            mpc = self._mpc[vid]
            res = mpc.solve(x0, refs, b_pitch, b_roll)
            if res.ok:
                u = mpc.first_input(res)
                assert res.x is not None
                self._plan[vid] = (t_s, res.x[mpc.nxv :].reshape(-1, 3))
                info.predicted_ned_m[vid] = mpc.states(res)[:, :3]
            elif vid in self._plan:
                t_plan, inputs = self._plan[vid]
                k = min(len(inputs) - 1, int(round((t_s - t_plan) / self.config.step_s)))
                u = inputs[k]
                info.fallbacks[vid] = "previous_plan"
            else:
                info.fallbacks[vid] = "hold"
                out[vid] = SetpointCommand(position_ned_m=pos, yaw_rad=reference.leader_yaw_rad)
                continue
            # The model's own attitude after this step (the open-loop observer).
            x1 = mpc.a_dyn @ x0 + mpc.b_dyn @ u
            self._angles[vid] = x1[ANG]
            out[vid] = self._command(vid, u, obs, reference.leader_yaw_rad, x1[ANG])
        info.solve_ms = (time.perf_counter() - t0) * 1e3
        info.extra["reach_ms"] = reach_ms
        info.extra["_controller"] = (
            t_s,
            {
                vid: (int(o.controller_saturated_axes), float(o.controller_nn_weight_norm))
                for vid, o in observations.items()
                if vid in self._mpc
            },
        )
        self.last_info = info
        return out

    def _references(self, reference: FormationReference, offset: np.ndarray) -> np.ndarray:
        h, dt = self.config.horizon_steps, self.config.step_s
        ts = (np.arange(h) + 1.0) * dt
        lp = np.asarray(reference.leader_position_ned_m, float)
        lv = np.asarray(reference.leader_velocity_ned_mps, float)
        refs = np.zeros((h, NX))
        refs[:, 0:3] = lp + offset + ts[:, None] * lv
        refs[:, 3:6] = lv
        return refs

    def _command(
        self, vid: str, u: np.ndarray, obs: VehicleObservation, yaw_rad: float, tilt: np.ndarray
    ) -> SetpointCommand:
        pitch, roll, a_t = float(u[0]), float(u[1]), float(u[2])
        if self.config.pch:  # (6.18): the hedge's angle equivalent, roll/pitch channels
            w2 = self.config.rm_omega_radps**2
            h_roll, h_pitch, _ = obs.controller_hedge_radps2
            roll -= h_roll / w2
            pitch -= h_pitch / w2
        # The thrust whose vertical component is m (g + a_T) at the commanded tilt (the inverse
        # of the thesis's translational dynamics, 5.36): the hover model's a_T is vertical.
        tilt_cos = max(0.3, float(np.cos(tilt[0]) * np.cos(tilt[1])))
        fraction = self._mass[vid] * (G_MPS2 + a_t) / (tilt_cos * self._max_thrust[vid])
        return SetpointCommand(
            roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw_rad, thrust_fraction=min(1.0, max(0.0, fraction))
        )
