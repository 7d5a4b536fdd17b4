"""The 6-DOF plane's airframe data file (YAML, the layout of vehicles/airframes/aerosonde.yaml)
and the flight envelope the guidance reads from it (vehicles/fixed_wing_6dof.py holds the
aerodynamics and the dynamics; its SixDofParams defaults are the same Aerosonde)."""

from __future__ import annotations

import math
from pathlib import Path

from vehicles.fixed_wing import FixedWingParams
from vehicles.fixed_wing_6dof import SixDofParams

DEFAULT_AIRFRAME_FILE = Path(__file__).resolve().parent / "airframes" / "aerosonde.yaml"
_isfinite = math.isfinite


class AirframeFileError(ValueError):
    """An airframe data file that cannot be used; the message says which key and why."""


_FILE_KEYS = {
    "mass_kg": "mass_kg",
    "inertia_kgm2.jx": "jx_kgm2",
    "inertia_kgm2.jy": "jy_kgm2",
    "inertia_kgm2.jz": "jz_kgm2",
    "inertia_kgm2.jxz": "jxz_kgm2",
    "wing_area_m2": "wing_area_m2",
    "span_m": "span_m",
    "chord_m": "chord_m",
    "oswald_efficiency": "oswald_efficiency",
    "air_density_kgpm3": "air_density_kgpm3",
    "longitudinal.CL0": "cl0",
    "longitudinal.CL_alpha": "cl_alpha",
    "longitudinal.CL_q": "cl_q",
    "longitudinal.CL_delta_e": "cl_de",
    "longitudinal.CD_p": "cd_p",
    "longitudinal.CD_q": "cd_q",
    "longitudinal.CD_delta_e": "cd_de",
    "longitudinal.Cm0": "cm0",
    "longitudinal.Cm_alpha": "cm_alpha",
    "longitudinal.Cm_q": "cm_q",
    "longitudinal.Cm_delta_e": "cm_de",
    "longitudinal.M": "blend_rate",
    "longitudinal.alpha0_rad": "blend_alpha0_rad",
    "lateral.CY0": "cy0",
    "lateral.CY_beta": "cy_beta",
    "lateral.CY_p": "cy_p",
    "lateral.CY_r": "cy_r",
    "lateral.CY_delta_a": "cy_da",
    "lateral.CY_delta_r": "cy_dr",
    "lateral.Cl0": "cl_roll0",
    "lateral.Cl_beta": "cl_beta",
    "lateral.Cl_p": "cl_p",
    "lateral.Cl_r": "cl_r",
    "lateral.Cl_delta_a": "cl_da",
    "lateral.Cl_delta_r": "cl_dr",
    "lateral.Cn0": "cn0",
    "lateral.Cn_beta": "cn_beta",
    "lateral.Cn_p": "cn_p",
    "lateral.Cn_r": "cn_r",
    "lateral.Cn_delta_a": "cn_da",
    "lateral.Cn_delta_r": "cn_dr",
    "propulsion.static_thrust_n": "static_thrust_n",
    "propulsion.pitch_speed_mps": "pitch_speed_mps",
    "propulsion.propeller_diameter_m": "propeller_diameter_m",
    "propulsion.efficiency": "propulsion_efficiency",
    "propulsion.avionics_power_w": "avionics_power_w",
    "surfaces_max_rad.aileron": "max_aileron_rad",
    "surfaces_max_rad.elevator": "max_elevator_rad",
    "surfaces_max_rad.rudder": "max_rudder_rad",
    "launcher.rail_height_m": "rail_height_m",
    "launcher.rail_pitch_rad": "rail_pitch_rad",
    "launcher.acceleration_mps2": "launch_acceleration_mps2",
    "launcher.release_airspeed_mps": "launch_release_airspeed_mps",
    "skid_friction_coeff": "skid_friction_coeff",
    "envelope.min_airspeed_mps": "min_airspeed_mps",
    "envelope.cruise_airspeed_mps": "cruise_airspeed_mps",
    "envelope.max_airspeed_mps": "max_airspeed_mps",
    "envelope.max_bank_rad": "max_bank_rad",
    "envelope.max_climb_mps": "max_climb_mps",
    "envelope.max_sink_mps": "max_sink_mps",
}


def _flatten(tree, prefix: str, out: dict) -> None:
    for key, value in tree.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            _flatten(value, path + ".", out)
        else:
            out[path] = value


def load_airframe(path: str | Path = DEFAULT_AIRFRAME_FILE) -> SixDofParams:
    """Read an airframe data file (YAML, the layout of vehicles/airframes/aerosonde.yaml).

    Every key is required, unknown keys are refused (a typo must not silently fall back to a
    default) and the file must name its `sources:`. Raises AirframeFileError listing every problem.
    """
    import yaml

    from vehicles.yaml_files import load_yaml

    path = Path(path)
    try:
        tree = load_yaml(path.read_text(encoding="utf-8"))  # a key given twice is refused
    except OSError as exc:
        raise AirframeFileError(f"{path}: cannot read: {exc}") from exc
    except yaml.YAMLError as exc:
        raise AirframeFileError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(tree, dict):
        raise AirframeFileError(f"{path}: top level must be a mapping")
    problems = []
    sources = tree.pop("sources", None)
    if not (isinstance(sources, list) and sources and all(isinstance(s, str) for s in sources)):
        problems.append("sources: a non-empty list of strings naming where the numbers come from is required")
    flat: dict = {}
    _flatten(tree, "", flat)
    values = {}
    for key, value in flat.items():
        if key not in _FILE_KEYS:
            problems.append(f"{key}: unknown key")
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not _isfinite(value):
            problems.append(f"{key}: must be a finite number, got {value!r}")
        else:
            values[_FILE_KEYS[key]] = float(value)
    for key in _FILE_KEYS:
        if key not in flat:
            problems.append(f"{key}: missing")
    if problems:
        raise AirframeFileError(f"{path}: " + "; ".join(problems))
    try:
        return SixDofParams(**values)
    except ValueError as exc:
        raise AirframeFileError(f"{path}: {exc}") from exc


def performance_params(p: SixDofParams) -> FixedWingParams:
    """The airframe's flight envelope as the FixedWingParams the guidance and the SITL read.

    The aerodynamic fields of FixedWingParams (CD0, k, CL_alpha) get the 6-DOF's numbers at
    cruise so every helper that uses them gives sensible figures; the 6-DOF itself never reads them.
    """
    return FixedWingParams(
        mass_kg=p.mass_kg,
        wing_area_m2=p.wing_area_m2,
        air_density_kgpm3=p.air_density_kgpm3,
        stall_airspeed_mps=p.stall_airspeed_mps,
        min_airspeed_mps=p.min_airspeed_mps,
        cruise_airspeed_mps=p.cruise_airspeed_mps,
        max_airspeed_mps=p.max_airspeed_mps,
        tau_airspeed_s=2.0,  # 1 / omega_V of the NDI speed loop
        tau_heading_s=0.95,  # 1 / omega_psi + 1 / omega_phi of the NDI (course then bank lag)
        tau_climb_s=0.5,
        max_bank_rad=p.max_bank_rad,
        max_climb_mps=p.max_climb_mps,
        max_sink_mps=p.max_sink_mps,
        max_thrust_n=p.static_thrust_n,
        zero_lift_drag_coeff=p.cd_p,
        induced_drag_factor=p.induced_drag_factor,
        lift_slope_per_rad=p.cl_alpha,
        rotation_airspeed_mps=p.launch_release_airspeed_mps,
        rolling_friction_coeff=p.skid_friction_coeff,
        braking_friction_coeff=p.skid_friction_coeff,
        propeller_diameter_m=p.propeller_diameter_m,
        propulsion_efficiency=p.propulsion_efficiency,
        avionics_power_w=p.avionics_power_w,
    )
