"""The leader_follower_smc planner's parameters: the one declaration.

Chen & Deng 2023 give none of the controller's numbers (no c, no gains, no sample time; method
note docs/methods/chen2023_leader_follower.md section 4.1): the ones they do give are used
(the 5-node tanh network, its inertia 0.1), everything else is a project choice, named as such
in its description, with the reasoning in the method note, section 9.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import NonNegative, Positive
from gcs.planners.base import PlannerConfig


class LeaderFollowerSmcConfig(PlannerConfig):
    """Chen & Deng 2023: the follower's sliding mode per axis at the formation loop."""

    vehicle_types: ClassVar[tuple[Literal["quad", "plane"], ...]] = ("quad",)  # the paper's quadrotors
    leader_type: ClassVar[Literal["vehicle"]] = "vehicle"

    type: Literal["leader_follower_smc"]
    law: Literal["proposed", "pid", "sign_smc"] = Field(
        "proposed",
        description="proposed: the paper's sliding mode (eq. 10 + the PIDNN-tuned switching term with the "
        "piecewise-power reaching law); pid: the per-axis PID of Fig. 4(b); sign_smc: plain SMC, sgn(s) "
        "with a constant gain (Fig. 4(c), Fig. 5(a) 'before improvement')",
    )
    gain_network: Literal["pid3", "tanh5"] = Field(
        "pid3",
        description="the switching-gain network of the proposed law: pid3, the 3-branch P/I/D sigmoid "
        "network of eqs. 8-9; tanh5, one hidden layer of 5 tanh nodes (paper section 5.1)",
    )
    reaching: Literal["power", "sat", "sign"] = Field(
        "power",
        description="the proposed law's reaching term: power, the piecewise-power law (reconstruction of "
        "the lost 'fast piecewise power approach factor'); sat, a boundary layer; sign, sgn(s)",
    )
    rate_hz: Positive = Field(20.0, le=200.0, description="setpoint rate (project choice; paper silent)")
    # Sliding surface s = c e1 + e2 (eq. 30) and the exponential reaching gain k1 (project choices).
    c_xy_per_s: Positive = Field(1.5, description="surface slope c, horizontal axes (project choice)")
    c_z_per_s: Positive = Field(1.5, description="surface slope c, vertical axis (project choice)")
    k1_xy_per_s: Positive = Field(
        3.0, description="exponential reaching gain k1, horizontal (project choice)"
    )
    k1_z_per_s: Positive = Field(3.0, description="exponential reaching gain k1, vertical (project choice)")
    phi_mps: Positive = Field(
        0.5, description="boundary-layer width of the reaching law, in s units (project)"
    )
    # The switching gain rho_hat (eq. 8): PIDNN output, adapted online (the law is lost; ours).
    rho_min_mps2: NonNegative = Field(0.1, description="floor of the switching gain (project choice)")
    initial_weights_mps2: tuple[NonNegative, NonNegative, NonNegative] = Field(
        (0.1, 0.1, 0.05), description="PIDNN output weights (P, I, D) at the start (project choice)"
    )
    max_weight_mps2: Positive = Field(
        0.3, description="each weight's bound: the gain stays <= rho_min + 3 w_max (project choice, note 9.5)"
    )
    adaptation_rate: Positive = Field(5.0, description="Gamma: weight growth per unit |s| (project choice)")
    leakage_per_s: NonNegative = Field(0.2, description="sigma-modification back to the initial weights")
    input_scale_mps: Positive = Field(
        0.05, description="PIDNN input scale s_ref: the P and I branches see |s| / s_ref (project choice)"
    )
    learn_window: Positive = Field(
        1.0,
        description="the weights learn only while |s| < learn_window phi: near the surface, not in a "
        "transient (project choice)",
    )
    adapt_gain: bool = Field(True, description="false: the network's weights stay at their initial values")
    tanh5_momentum: float = Field(
        0.1, ge=0.0, lt=1.0, description="tanh5: inertia of the weight updates (paper section 5.1: 0.1)"
    )
    alpha_in: float = Field(0.5, gt=0.0, lt=1.0, description="power-law exponent inside the layer (project)")
    alpha_out: float = Field(1.5, gt=1.0, le=3.0, description="power-law exponent outside it (project)")
    switching_cap: float = Field(
        2.0, ge=1.0, le=10.0, description="far-field switching at most this x rho_hat"
    )
    # Baselines.
    sign_gain_mps2: Positive = Field(
        0.5,
        description="sign_smc: the constant switching gain rho_bar (project choice: about the wind "
        "mission's lumped disturbance, method note 9.5)",
    )
    pid_kp_per_s2: Positive = Field(4.5, description="pid: K_p (project choice: c k1, the SMC's linear part)")
    pid_ki_per_s3: NonNegative = Field(1.0, description="pid: K_i (project choice)")
    pid_kd_per_s: Positive = Field(4.5, description="pid: K_d (project choice: c + k1)")
    pid_integral_limit_m_s: Positive = Field(
        2.0, description="pid: bound of the error integral (anti-windup)"
    )
    # The nominal model Mn x_ddot + k_d x_dot = u + rho of each axis (method note 9.2).
    nominal_model: Literal["identified", "airframe"] = Field(
        "identified",
        description="identified: Mn and k_d fitted to acceleration steps flown on each airframe's model "
        "(the paper's feature modelling); airframe: Mn = 1, k_d = the airframe's linear drag over its mass",
    )
    max_speed_mps: Positive | None = Field(
        None, description="horizontal speed bound of the surface; null: the vehicle's limit (else 12 m/s)"
    )
    max_vertical_speed_mps: Positive = Field(3.0, description="vertical speed bound (PX4 MPC_Z_VEL_MAX_UP)")
    max_vertical_accel_mps2: Positive = Field(4.0, description="bound of the vertical acceleration setpoint")

    @model_validator(mode="after")
    def _consistent(self) -> LeaderFollowerSmcConfig:
        if any(w > self.max_weight_mps2 for w in self.initial_weights_mps2):
            raise PydanticCustomError(
                "weights", "initial_weights_mps2 {w} must not exceed max_weight_mps2 ({m})",
                {"w": list(self.initial_weights_mps2), "m": self.max_weight_mps2},
            )  # fmt: skip
        if self.law != "proposed" and (self.gain_network != "pid3" or self.reaching != "power"):
            raise PydanticCustomError(
                "law",
                "gain_network and reaching belong to the proposed law, not law: {law}",
                {"law": self.law},
            )
        return self

    @model_validator(mode="after")
    def _sampled_loop_stable(self) -> LeaderFollowerSmcConfig:
        """The nominal loop, a double integrator under u = -K [e, e_dot] held for 1 / rate_hz, must be
        stable: too stiff a law for the setpoint rate is refused (the onboard lag only makes it worse)."""
        t = 1.0 / self.rate_hz
        loops = (
            (
                ("c_xy_per_s", "k1_xy_per_s"),
                self.c_xy_per_s * self.k1_xy_per_s,
                self.c_xy_per_s + self.k1_xy_per_s,
            ),
            (("c_z_per_s", "k1_z_per_s"), self.c_z_per_s * self.k1_z_per_s, self.c_z_per_s + self.k1_z_per_s),
            (("pid_kp_per_s2", "pid_kd_per_s"), self.pid_kp_per_s2, self.pid_kd_per_s),
        )
        for names, kp, kd in loops:
            if not sampled_double_integrator_stable(kp, kd, t):
                raise PydanticCustomError(
                    "sampled_loop",
                    "{a} and {b} are too stiff for rate_hz {r}: the sampled nominal loop is unstable",
                    {"a": names[0], "b": names[1], "r": self.rate_hz},
                )
        return self


def sampled_double_integrator_stable(kp: float, kd: float, period_s: float) -> bool:
    """x = [e, e_dot], x+ = (A - B K) x with A = [[1, T], [0, 1]], B = [T^2/2, T], K = [kp, kd]:
    both eigenvalues inside the unit circle (Jury: |det| < 1 and |trace| < 1 + det)."""
    t = period_s
    a11, a12 = 1.0 - kp * t * t / 2.0, t - kd * t * t / 2.0
    a21, a22 = -kp * t, 1.0 - kd * t
    trace, det = a11 + a22, a11 * a22 - a12 * a21
    return abs(det) < 1.0 and abs(trace) < 1.0 + det
