"""LiPo battery model and propulsion power (vehicles/battery.py)."""

import math

import pytest

from vehicles.battery import (
    Battery,
    BatteryParams,
    fixed_wing_electrical_power_w,
    multirotor_electrical_power_w,
)
from vehicles.quadcopter import QuadParams

HOVER_THRUST_N = QuadParams().weight_n / 4.0
HOVER_POWER_W = multirotor_electrical_power_w([HOVER_THRUST_N] * 4, rotor_radius_m=0.1)


def test_full_pack_reads_12_6_v_open_circuit_and_empty_pack_its_knee():
    b = Battery()
    assert b.open_circuit_voltage_v == pytest.approx(12.6)
    assert b.voltage_v == pytest.approx(12.6)  # no load yet, no sag
    assert b.cell_voltage_v == pytest.approx(4.2)
    assert b.remaining == 1.0 and b.consumed_mah == 0.0 and b.current_a == 0.0
    half = Battery(initial_remaining=0.5)
    half.step(0.0, 0.0)
    assert 3.7 < half.open_circuit_voltage_v / 3 < 3.9  # the plateau
    low = Battery(initial_remaining=0.02)
    low.step(0.0, 0.0)
    assert low.open_circuit_voltage_v / 3 < 3.5  # the steep drop below 10 %


def test_voltage_sags_by_i_r_under_load_and_recovers_when_the_load_drops():
    params = BatteryParams()
    b = Battery(params)
    b.step(200.0, 0.01)
    sag = b.open_circuit_voltage_v - b.voltage_v
    assert b.current_a > 15.0
    assert sag == pytest.approx(b.current_a * params.internal_resistance_ohm, rel=1e-12)
    # The load gets the power it asked for (plus the avionics) at the sagged voltage.
    assert b.voltage_v * b.current_a == pytest.approx(200.0 + params.avionics_power_w, rel=1e-12)
    assert not b.power_limited
    loaded_v = b.voltage_v
    b.step(0.0, 0.01)
    assert b.voltage_v > loaded_v + 0.4
    assert b.open_circuit_voltage_v - b.voltage_v == pytest.approx(
        b.current_a * params.internal_resistance_ohm, rel=1e-12
    )
    assert b.current_a == pytest.approx(params.avionics_power_w / b.voltage_v, rel=1e-12)


def test_more_power_than_the_pack_can_give_is_clamped_at_its_maximum_power_point():
    params = BatteryParams()
    b = Battery(params)
    p_max = b.max_power_w
    assert p_max == pytest.approx(12.6**2 / (4 * params.internal_resistance_ohm))
    b.step(10 * p_max, 0.01)
    assert b.power_limited
    assert b.current_a == pytest.approx(12.6 / (2 * params.internal_resistance_ohm))
    assert b.voltage_v == pytest.approx(12.6 / 2)
    assert b.delivered_power_w == pytest.approx(p_max)
    assert all(math.isfinite(x) for x in (b.voltage_v, b.current_a, b.consumed_mah, b.consumed_energy_j))


def test_an_ideal_pack_without_resistance_does_not_sag():
    b = Battery(BatteryParams(internal_resistance_ohm=0.0, avionics_power_w=0.0))
    b.step(126.0, 1.0)
    assert b.voltage_v == pytest.approx(12.6) and b.current_a == pytest.approx(10.0)
    assert b.max_power_w == math.inf and not b.power_limited


def test_hover_figures_of_the_default_hummingbird():
    # Momentum theory with FM 0.6 and 80 % drive efficiency: about 65 W for the four rotors.
    assert 60.0 < HOVER_POWER_W < 80.0
    assert HOVER_POWER_W == pytest.approx(64.7, abs=0.1)


def test_hover_drains_the_default_pack_in_15_to_25_minutes_monotonically():
    b = Battery()
    dt_s = 1.0
    t_s = 0.0
    integral_mah = 0.0
    previous = b.remaining
    while not b.depleted:
        b.step(HOVER_POWER_W, dt_s)
        t_s += dt_s
        if not b.depleted:
            integral_mah += b.current_a * dt_s / 3.6
            assert b.consumed_mah == pytest.approx(integral_mah, rel=1e-9)
        assert b.remaining < previous
        previous = b.remaining
        assert t_s < 3600.0
    assert 15.0 * 60.0 < t_s < 25.0 * 60.0
    assert b.consumed_mah == pytest.approx(2100.0)
    assert b.remaining == 0.0
    # Delivered energy: 2.1 Ah at a mean pack voltage of about 11.4 V.
    assert 20.0 * 3600 < b.consumed_energy_j < 26.0 * 3600


def test_current_rises_as_the_pack_voltage_falls_at_constant_power():
    b = Battery()
    b.step(HOVER_POWER_W, 0.0)
    full_a = b.current_a
    low = Battery(initial_remaining=0.05)
    low.step(HOVER_POWER_W, 0.0)
    assert low.current_a > full_a * 1.1
    assert b.consumed_mah == 0.0  # a zero-length step draws no charge


def test_a_depleted_pack_delivers_nothing_and_reads_its_resting_empty_voltage():
    b = Battery(initial_remaining=1e-6)  # 0.0021 mAh: empties within the first step
    b.step(HOVER_POWER_W, 1.0)
    assert b.depleted and b.remaining == 0.0
    assert b.consumed_mah == pytest.approx(2100.0 * 1e-6)
    assert b.current_a == 0.0 and b.delivered_power_w == 0.0 and b.max_power_w == 0.0
    assert b.power_limited
    assert b.voltage_v == pytest.approx(3 * 3.27) and b.open_circuit_voltage_v == pytest.approx(3 * 3.27)
    energy = b.consumed_energy_j
    b.step(HOVER_POWER_W, 10.0)
    assert b.current_a == 0.0 and b.consumed_energy_j == energy and b.remaining == 0.0
    assert b.power_limited
    b.step(0.0, 1.0)  # still draws the avionics, so it is still limited
    assert b.power_limited
    empty = Battery(BatteryParams(avionics_power_w=0.0), initial_remaining=0.0)
    empty.step(0.0, 1.0)
    assert empty.depleted and not empty.power_limited and empty.voltage_v == pytest.approx(9.81)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"power_w": -1.0, "dt_s": 0.01}, "power_w"),
        ({"power_w": math.nan, "dt_s": 0.01}, "power_w"),
        ({"power_w": math.inf, "dt_s": 0.01}, "power_w"),
        ({"power_w": 10.0, "dt_s": -0.01}, "dt_s"),
        ({"power_w": 10.0, "dt_s": math.nan}, "dt_s"),
    ],
)
def test_bad_step_input_raises_naming_the_argument_and_changes_nothing(kwargs, name):
    b = Battery()
    with pytest.raises(ValueError, match=name):
        b.step(**kwargs)
    assert b.remaining == 1.0 and b.consumed_mah == 0.0


def test_bad_parameters_raise_naming_the_argument():
    with pytest.raises(ValueError, match="initial_remaining"):
        Battery(initial_remaining=1.5)
    with pytest.raises(ValueError, match="initial_remaining"):
        Battery(initial_remaining=math.nan)
    with pytest.raises(ValueError, match="capacity_mah"):
        BatteryParams(capacity_mah=0.0)
    with pytest.raises(ValueError, match="internal_resistance_ohm"):
        BatteryParams(internal_resistance_ohm=-0.01)
    with pytest.raises(ValueError, match="cells"):
        BatteryParams(cells=0)
    with pytest.raises(ValueError, match="ocv_per_cell_v"):
        BatteryParams(ocv_per_cell_v=((0.0, 4.2), (1.0, 3.3)))
    with pytest.raises(ValueError, match="rotor_radius_m"):
        multirotor_electrical_power_w([1.0], rotor_radius_m=0.0)
    with pytest.raises(ValueError, match="rotor_thrusts_n"):
        multirotor_electrical_power_w([1.0, math.nan], rotor_radius_m=0.1)
    with pytest.raises(ValueError, match="figure_of_merit"):
        multirotor_electrical_power_w([1.0], rotor_radius_m=0.1, figure_of_merit=0.0)
    with pytest.raises(ValueError, match="thrust_n"):
        fixed_wing_electrical_power_w(math.nan, 10.0)
    with pytest.raises(ValueError, match="propulsive_efficiency"):
        fixed_wing_electrical_power_w(5.0, 10.0, propulsive_efficiency=1.5)


def test_multirotor_power_follows_momentum_theory_and_ignores_non_positive_thrust():
    one = multirotor_electrical_power_w([2.0], rotor_radius_m=0.1)
    ideal = 2.0**1.5 / math.sqrt(2 * 1.225 * math.pi * 0.01)
    assert one == pytest.approx(ideal / (0.6 * 0.8))
    assert multirotor_electrical_power_w([2.0, 0.0, -1.0], rotor_radius_m=0.1) == pytest.approx(one)
    assert multirotor_electrical_power_w([8.0], rotor_radius_m=0.1) == pytest.approx(8.0 * one)  # T^1.5
    assert multirotor_electrical_power_w([], rotor_radius_m=0.1) == 0.0


def test_fixed_wing_power_is_thrust_times_airspeed_with_a_static_floor():
    assert fixed_wing_electrical_power_w(4.0, 15.0) == pytest.approx(4.0 * 15.0 / 0.5)
    static = fixed_wing_electrical_power_w(4.0, 0.0)
    assert static > 0.0
    assert static == pytest.approx(fixed_wing_electrical_power_w(4.0, 2.0))
    assert fixed_wing_electrical_power_w(0.0, 15.0) == 0.0
    assert fixed_wing_electrical_power_w(-2.0, 15.0) == 0.0
