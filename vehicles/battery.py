"""LiPo battery of a simulated vehicle, and the electrical power its propulsion draws.

Pure models, no I/O, plain floats (`Battery.step` runs at 400 Hz per vehicle). The autopilot
reads the pack for BATTERY_STATUS / SYS_STATUS and the low/critical battery failsafes.

The pack is an open-circuit voltage source that depends on the state of charge, in series
with a constant internal resistance R. A load drawing electrical power P takes the current I
with P = V_terminal I and V_terminal = V_oc(soc) - I R, i.e. R I^2 - V_oc I + P = 0. Of the two
roots the physical one is the smaller current (the larger root is the same power burnt mostly
inside the pack, past the maximum-power point I = V_oc / 2R, P_max = V_oc^2 / 4R).

Where the numbers come from (BatteryParams defaults):
- 3 cells, 2100 mAh: the AscTec Hummingbird's stock 3S 2100 mAh LiPo (the airframe of
  vehicles/quadcopter.py), which AscTec rates for about 20 min of hover without payload.
- Internal resistance 0.03 ohm for the whole pack: 10 mOhm per cell, what hobby chargers
  typically measure on a fresh 20-30C cell of about 2 Ah (8-12 mOhm). Not a Hummingbird
  measurement. At the 5.4-6.4 A of hover it sags the pack by 0.16-0.19 V.
- Open-circuit voltage per cell vs state of charge: the resting-voltage table commonly
  published for RC LiPo cells (4.20 V full, a long plateau around 3.7-3.9 V, the steep knee
  below 10 %, 3.27 V empty). A typical curve, not measured on this pack.
- Avionics 3 W: project estimate for a small quad's flight controller, GPS and telemetry
  radio (0.2-0.6 A at 5 V through a regulator), drawn whenever the battery is stepped.

Depleted pack (remaining == 0): it delivers no more current (what the ESCs' low-voltage cutoff
and the cells' collapse do in reality). `current_a` and `delivered_power_w` are 0,
`power_limited` is true whenever power is asked for, and `voltage_v` reads the open-circuit
voltage of an empty pack (no current, so no sag): 3.27 V per cell, 9.8 V for 3S. The vehicle
must take `delivered_power_w` (or `power_limited`) as the power it got; the autopilot sees
`remaining == 0` and the voltage of an empty pack.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Iterable
from dataclasses import dataclass

# (state of charge 0..1, resting voltage per cell V), ascending. See the module docstring.
LIPO_OCV_PER_CELL_V: tuple[tuple[float, float], ...] = (
    (0.00, 3.27),
    (0.05, 3.61),
    (0.10, 3.69),
    (0.15, 3.71),
    (0.20, 3.73),
    (0.25, 3.75),
    (0.30, 3.77),
    (0.35, 3.79),
    (0.40, 3.80),
    (0.45, 3.82),
    (0.50, 3.84),
    (0.55, 3.85),
    (0.60, 3.87),
    (0.65, 3.91),
    (0.70, 3.95),
    (0.75, 3.98),
    (0.80, 4.02),
    (0.85, 4.08),
    (0.90, 4.11),
    (0.95, 4.15),
    (1.00, 4.20),
)

_AS_PER_MAH = 3.6  # 1 mAh = 3.6 C (ampere-seconds)


@dataclass(frozen=True, slots=True)
class BatteryParams:
    cells: int = 3
    capacity_mah: float = 2100.0
    internal_resistance_ohm: float = 0.03  # whole pack
    ocv_per_cell_v: tuple[tuple[float, float], ...] = LIPO_OCV_PER_CELL_V
    avionics_power_w: float = 3.0

    def __post_init__(self) -> None:
        if not (isinstance(self.cells, int) and self.cells >= 1):
            raise ValueError(f"cells must be an integer >= 1, got {self.cells!r}")
        if not 0.0 < self.capacity_mah < math.inf:
            raise ValueError(f"capacity_mah must be positive and finite, got {self.capacity_mah!r}")
        if not 0.0 <= self.internal_resistance_ohm < math.inf:
            raise ValueError(
                f"internal_resistance_ohm must be >= 0 and finite, got {self.internal_resistance_ohm!r}"
            )
        if not 0.0 <= self.avionics_power_w < math.inf:
            raise ValueError(f"avionics_power_w must be >= 0 and finite, got {self.avionics_power_w!r}")
        curve = self.ocv_per_cell_v
        if len(curve) < 2 or curve[0][0] != 0.0 or curve[-1][0] != 1.0:
            raise ValueError("ocv_per_cell_v must have at least two points, from soc 0.0 to soc 1.0")
        for (s0, v0), (s1, v1) in zip(curve, curve[1:]):
            if not (s1 > s0 and v1 >= v0 > 0.0):
                raise ValueError(
                    "ocv_per_cell_v must have strictly increasing soc and positive, non-decreasing voltage"
                )

    @property
    def full_voltage_v(self) -> float:
        return self.cells * self.ocv_per_cell_v[-1][1]

    @property
    def empty_voltage_v(self) -> float:
        return self.cells * self.ocv_per_cell_v[0][1]


class Battery:
    """State of one pack; `step` draws power for dt_s and updates the readings."""

    __slots__ = (
        "params",
        "_cells",
        "_r_ohm",
        "_avionics_w",
        "_capacity_as",
        "_charge_as",
        "_consumed_as",
        "_consumed_j",
        "_soc_pts",
        "_v_pts",
        "_slopes",
        "_v_oc",
        "_current_a",
        "_voltage_v",
        "_delivered_w",
        "_power_limited",
    )

    def __init__(self, params: BatteryParams | None = None, initial_remaining: float = 1.0) -> None:
        if not 0.0 <= initial_remaining <= 1.0:
            raise ValueError(f"initial_remaining must be in [0, 1], got {initial_remaining!r}")
        p = params if params is not None else BatteryParams()
        self.params = p
        self._cells = p.cells
        self._r_ohm = p.internal_resistance_ohm
        self._avionics_w = p.avionics_power_w
        self._capacity_as = p.capacity_mah * _AS_PER_MAH
        self._charge_as = self._capacity_as * initial_remaining
        self._consumed_as = 0.0
        self._consumed_j = 0.0
        # Pack voltages (per cell x cells) and slopes of the piecewise linear curve.
        self._soc_pts = tuple(s for s, _ in p.ocv_per_cell_v)
        self._v_pts = tuple(v * p.cells for _, v in p.ocv_per_cell_v)
        self._slopes = tuple(
            (v1 - v0) / (s1 - s0)
            for s0, v0, s1, v1 in zip(self._soc_pts, self._v_pts, self._soc_pts[1:], self._v_pts[1:])
        )
        self._v_oc = self._ocv(self._charge_as / self._capacity_as)
        self._current_a = 0.0
        self._voltage_v = self._v_oc
        self._delivered_w = 0.0
        self._power_limited = False

    def _ocv(self, soc: float) -> float:
        pts = self._soc_pts
        k = bisect_right(pts, soc) - 1
        if k < 0:
            return self._v_pts[0]
        if k >= len(self._slopes):
            return self._v_pts[-1]
        return self._v_pts[k] + self._slopes[k] * (soc - pts[k])

    def step(self, power_w: float, dt_s: float) -> None:
        """Draw `power_w` (propulsion; the avionics' constant draw is added) for `dt_s` seconds.

        Explicit in the state of charge: the open-circuit voltage is the one at the start of
        the step (at 400 Hz the charge moves by ~1e-6 of capacity per step). If the pack cannot
        deliver the power (P > V_oc^2 / 4R) it gives its maximum power, at I = V_oc / 2R, and
        `power_limited` is set. The step in which the pack empties delivers what charge is left
        and leaves it depleted.
        """
        if not 0.0 <= power_w < math.inf:
            raise ValueError(f"power_w must be >= 0 and finite, got {power_w!r}")
        if not 0.0 <= dt_s < math.inf:
            raise ValueError(f"dt_s must be >= 0 and finite, got {dt_s!r}")
        total_w = power_w + self._avionics_w
        charge_as = self._charge_as
        if charge_as <= 0.0:
            self._set_depleted(total_w)
            return
        v_oc = self._ocv(charge_as / self._capacity_as)
        r = self._r_ohm
        disc = v_oc * v_oc - 4.0 * r * total_w
        if disc >= 0.0:
            # Smaller root of R I^2 - V I + P = 0, in the form that stays exact for R -> 0.
            current = 2.0 * total_w / (v_oc + math.sqrt(disc))
            limited = False
        else:
            current = v_oc / (2.0 * r)
            limited = True
        voltage = v_oc - current * r
        delivered = voltage * current
        drawn_as = current * dt_s
        if drawn_as < charge_as:
            self._charge_as = charge_as - drawn_as
            self._consumed_as += drawn_as
            self._consumed_j += delivered * dt_s
            self._v_oc = v_oc
            self._current_a = current
            self._voltage_v = voltage
            self._delivered_w = delivered
            self._power_limited = limited
        else:
            # Empties within this step: the energy of the part of the step it still powered.
            self._consumed_as += charge_as
            self._consumed_j += delivered * dt_s * (charge_as / drawn_as)
            self._charge_as = 0.0
            self._set_depleted(total_w)

    def _set_depleted(self, total_w: float) -> None:
        self._v_oc = self._v_pts[0]
        self._voltage_v = self._v_oc
        self._current_a = 0.0
        self._delivered_w = 0.0
        self._power_limited = total_w > 0.0

    @property
    def voltage_v(self) -> float:
        """Terminal voltage under the present load (open-circuit voltage minus I R)."""
        return self._voltage_v

    @property
    def open_circuit_voltage_v(self) -> float:
        """Resting voltage at the present state of charge (as of the last step)."""
        return self._v_oc

    @property
    def cell_voltage_v(self) -> float:
        """Terminal voltage per cell (what a cell monitor reads under load)."""
        return self._voltage_v / self._cells

    @property
    def current_a(self) -> float:
        return self._current_a

    @property
    def delivered_power_w(self) -> float:
        """Electrical power the pack gave over the last step, avionics included."""
        return self._delivered_w

    @property
    def max_power_w(self) -> float:
        """Most power the pack can give now, V_oc^2 / 4R (inf for an ideal pack, 0 when depleted)."""
        if self._charge_as <= 0.0:
            return 0.0
        if self._r_ohm == 0.0:
            return math.inf
        return self._v_oc * self._v_oc / (4.0 * self._r_ohm)

    @property
    def power_limited(self) -> bool:
        """The last step asked for more power than the pack could give."""
        return self._power_limited

    @property
    def remaining(self) -> float:
        """Fraction of the capacity left, 0..1."""
        return self._charge_as / self._capacity_as

    @property
    def consumed_mah(self) -> float:
        """Charge drawn since this Battery was created."""
        return self._consumed_as / _AS_PER_MAH

    @property
    def consumed_energy_j(self) -> float:
        """Energy delivered at the terminals since this Battery was created."""
        return self._consumed_j

    @property
    def depleted(self) -> bool:
        return self._charge_as <= 0.0


def multirotor_electrical_power_w(
    rotor_thrusts_n: Iterable[float],
    rotor_radius_m: float,
    air_density_kgpm3: float = 1.225,
    figure_of_merit: float = 0.6,
    drive_efficiency: float = 0.8,
) -> float:
    """Electrical power of the rotors, from momentum theory: sum of T^1.5 / sqrt(2 rho A) / (FM eta).

    T^1.5 / sqrt(2 rho A) is a rotor's ideal induced power in hover (A = pi r^2); the figure of
    merit FM (0.5-0.7 for small fixed-pitch props) adds the profile and non-ideal losses, and
    `drive_efficiency` those of motor and ESC (about 0.85 x 0.95). Rotors with zero or negative
    thrust draw nothing. Climb and forward flight are not modelled (forward flight at moderate
    speed needs less induced power, so this is conservative).

    The default Hummingbird (vehicles/quadcopter.py: 0.68 kg, 8-inch props, r = 0.1 m) hovers
    with 1.668 N per rotor: 7.76 W ideal per rotor, 16.2 W electrical, 64.7 W for the four; with
    the 3 W avionics the pack gives 67.7 W, 5.4 A full to 6.4 A near empty, and the 2100 mAh
    pack lasts 21.2 min (24 Wh delivered); AscTec rates the real Hummingbird at about 20 min.
    """
    if not 0.0 < rotor_radius_m < math.inf:
        raise ValueError(f"rotor_radius_m must be positive and finite, got {rotor_radius_m!r}")
    if not 0.0 < air_density_kgpm3 < math.inf:
        raise ValueError(f"air_density_kgpm3 must be positive and finite, got {air_density_kgpm3!r}")
    if not 0.0 < figure_of_merit <= 1.0:
        raise ValueError(f"figure_of_merit must be in (0, 1], got {figure_of_merit!r}")
    if not 0.0 < drive_efficiency <= 1.0:
        raise ValueError(f"drive_efficiency must be in (0, 1], got {drive_efficiency!r}")
    total = 0.0
    for t in rotor_thrusts_n:
        if t > 0.0:
            total += t * math.sqrt(t)
        elif t != t:
            raise ValueError("rotor_thrusts_n must not contain NaN")
    if total == math.inf:
        raise ValueError("rotor_thrusts_n must be finite")
    disk_area_m2 = math.pi * rotor_radius_m * rotor_radius_m
    return total / (math.sqrt(2.0 * air_density_kgpm3 * disk_area_m2) * figure_of_merit * drive_efficiency)


# Airspeed below which the propeller is costed as if at this speed. Momentum theory puts the
# static induced velocity sqrt(T / (2 rho A)) of a 9-11 inch propeller of a small electric
# plane at 4-7 m/s for 3-6 N of thrust; 5 m/s is in that range.
FIXED_WING_STATIC_FLOOR_MPS = 5.0


def fixed_wing_electrical_power_w(
    thrust_n: float,
    airspeed_mps: float,
    propulsive_efficiency: float = 0.5,
    static_floor_mps: float = FIXED_WING_STATIC_FLOOR_MPS,
) -> float:
    """Electrical power of a propeller-driven plane: T max(V, V_floor) / eta.

    T V is the useful propulsive power; `propulsive_efficiency` (propeller x motor x ESC, about
    0.5 for small electric planes) turns it into electrical power. Without the floor a
    propeller producing thrust at standstill (take-off run, hand launch) would cost nothing;
    below `static_floor_mps` the air through the disc moves at about its induced velocity
    anyway, so the speed is floored there. Zero or negative thrust draws nothing.
    """
    if thrust_n != thrust_n or thrust_n == math.inf:
        raise ValueError(f"thrust_n must be finite, got {thrust_n!r}")
    if not -math.inf < airspeed_mps < math.inf:
        raise ValueError(f"airspeed_mps must be finite, got {airspeed_mps!r}")
    if not 0.0 < propulsive_efficiency <= 1.0:
        raise ValueError(f"propulsive_efficiency must be in (0, 1], got {propulsive_efficiency!r}")
    if not 0.0 <= static_floor_mps < math.inf:
        raise ValueError(f"static_floor_mps must be >= 0 and finite, got {static_floor_mps!r}")
    if thrust_n <= 0.0:
        return 0.0
    speed = airspeed_mps if airspeed_mps > static_floor_mps else static_floor_mps
    return thrust_n * speed / propulsive_efficiency
