"""What each vehicle does by itself when the GCS goes silent or its battery runs low.

A mission's `failsafe:` section, put on board in preflight as the dialect's own parameters (the
same ones a PX4 or ArduPilot vehicle acts on), so a fleet whose ground station dies comes down
without it: the vehicles' data-link-loss failsafe fires after `link_loss_timeout_s` without GCS
heartbeats while armed in the air (sitl/autopilot/commander.py `_check_gcs_link`, as PX4's
commander and ArduPilot's GCS failsafe do) and clears when the GCS is heard again.

Mapping (PX4 v1.14 parameter reference; ArduCopter / ArduPlane 4.5):
  link_loss        return            land              none
  PX4              NAV_DLL_ACT 2     NAV_DLL_ACT 3     NAV_DLL_ACT 0      timeout: COM_DL_LOSS_T
  ArduCopter       FS_GCS_ENABLE 1   FS_GCS_ENABLE 5   FS_GCS_ENABLE 0    timeout: FS_GCS_TIMEOUT
  ArduPlane        FS_GCS_ENABL 1 + FS_LONG_ACTN 1 (RTL)    FS_GCS_ENABL 0  timeout: FS_LONG_TIMEOUT
                   (ArduPlane's long failsafe has no land action: `land` is refused for it)
  low_battery      land                     return                          warn
  PX4              COM_LOW_BAT_ACT 2        3 (return at critical,          0
                   (land at critical)         land at emergency)
  ArduCopter       BATT_FS_LOW_ACT 1,       BATT_FS_LOW_ACT 2 (RTL),        0, 0
                   BATT_FS_CRT_ACT 1        BATT_FS_CRT_ACT 1 (land)
  ArduPlane        BATT_FS_LOW_ACT 2,       BATT_FS_LOW_ACT 1 (RTL),        0, 0
                   BATT_FS_CRT_ACT 2        BATT_FS_CRT_ACT 2 (land)
  return_alt_m     PX4 RTL_RETURN_ALT (m), ArduCopter RTL_ALT (cm), ArduPlane ALT_HOLD_RTL (cm);
                   omitted: the autopilot's default (PX4 60 m, ArduCopter 15 m, ArduPlane 100 m).

Defaults (project choices): data link loss -> return, as PX4 and ArduPilot recommend for a
vehicle that can no longer be commanded; low battery -> land where it is (the pack may not last
the way home); timeout 10 s (PX4's COM_DL_LOSS_T default; ArduPilot's 5 s is stricter). "hold"
is not offered: a vehicle holding forever is what an orphaned fleet must not do.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Literal

from pydantic import Field

from gcs.mission.fields import Loc
from gcs.mission.fields import Strict as _Strict
from gcs.mission.fields import as_map as _map

if TYPE_CHECKING:
    from gcs.link.vehicle_link import VehicleLink
    from gcs.mission.schema import Mission, Vehicle

LinkLossAction = Literal["return", "land", "none"]
BatteryAction = Literal["land", "return", "warn"]


class Failsafe(_Strict):
    link_loss: LinkLossAction = Field(
        "return", description="what each vehicle does when it hears no GCS heartbeat for link_loss_timeout_s"
    )
    link_loss_timeout_s: int = Field(
        10, ge=5, le=120, description="s without GCS heartbeats (PX4 takes 5..300 s, ArduPilot 2..120 s)"
    )
    low_battery: BatteryAction = Field("land", description="what each vehicle does when its battery runs low")
    return_alt_m: float | None = Field(
        None, ge=2.0, le=1000.0, description="m above home a return flies at (omitted: the autopilot's)"
    )


# PX4's INT32 parameters among these: PX4 encodes integers bytewise in PARAM_SET / PARAM_VALUE.
PX4_INT32 = frozenset({"NAV_DLL_ACT", "COM_DL_LOSS_T", "COM_LOW_BAT_ACT"})
_PX4_DLL = {"return": 2, "land": 3, "none": 0}
_PX4_BATTERY = {"land": 2, "return": 3, "warn": 0}
_COPTER_GCS = {"return": 1, "land": 5, "none": 0}
_COPTER_BATTERY = {"land": (1, 1), "return": (2, 1), "warn": (0, 0)}  # (low, critical)
_PLANE_BATTERY = {"land": (2, 2), "return": (1, 2), "warn": (0, 0)}


def failsafe_params(mission: Mission, vehicle: Vehicle) -> dict[str, float]:
    """The parameters (the vehicle's dialect's names and units) that put the mission's failsafe
    section on board `vehicle`; the runner sets them in preflight."""
    f = mission.failsafe
    if vehicle.dialect == "px4":
        out: dict[str, float] = {
            "NAV_DLL_ACT": _PX4_DLL[f.link_loss],
            "COM_DL_LOSS_T": f.link_loss_timeout_s,
            "COM_LOW_BAT_ACT": _PX4_BATTERY[f.low_battery],
        }
        if f.return_alt_m is not None:
            out["RTL_RETURN_ALT"] = f.return_alt_m
        return out
    if vehicle.type == "quad":
        low, critical = _COPTER_BATTERY[f.low_battery]
        out = {
            "FS_GCS_ENABLE": _COPTER_GCS[f.link_loss],
            "FS_GCS_TIMEOUT": float(f.link_loss_timeout_s),
            "BATT_FS_LOW_ACT": low,
            "BATT_FS_CRT_ACT": critical,
        }
        if f.return_alt_m is not None:
            out["RTL_ALT"] = round(f.return_alt_m * 100.0)
        return out
    low, critical = _PLANE_BATTERY[f.low_battery]
    out = {
        "FS_GCS_ENABL": 0 if f.link_loss == "none" else 1,
        "FS_LONG_TIMEOUT": float(f.link_loss_timeout_s),
        "BATT_FS_LOW_ACT": low,
        "BATT_FS_CRT_ACT": critical,
    }
    if f.link_loss == "return":
        out["FS_LONG_ACTN"] = 1
    if f.return_alt_m is not None:
        out["ALT_HOLD_RTL"] = round(f.return_alt_m * 100.0)
    return out


def failsafe_problems(data: Mapping) -> list[tuple[Loc, str]]:
    """Cross-field: an action a vehicle's autopilot does not have (on plain data, lenient)."""
    failsafe = _map(data.get("failsafe"))
    if failsafe.get("link_loss") != "land":
        return []
    vehicles = data.get("vehicles")
    problems: list[tuple[Loc, str]] = []
    for k, v in enumerate(vehicles if isinstance(vehicles, list) else []):
        v = _map(v)
        if v.get("type") == "plane" and v.get("dialect") == "ardupilot":
            problems.append(
                (
                    ("failsafe", "link_loss"),
                    f"vehicles.{k} is an ArduPilot plane: its GCS failsafe (FS_LONG_ACTN) has no land "
                    "action; use return",
                )
            )
    return problems


async def put_failsafe_on_board(link: VehicleLink, mission: Mission, vehicle: Vehicle) -> None:
    """Preflight: set `failsafe_params` on the vehicle (each echoed back, or CommandFailed)."""
    for name, value in failsafe_params(mission, vehicle).items():
        await link.set_param(name, value, int32_bytewise=vehicle.dialect == "px4" and name in PX4_INT32)
