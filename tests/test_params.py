"""Parameters: every listed one changes what it names, both encodings, persistence in a file."""

import math
import struct

import pytest

from sitl.autopilot.param_sets import param_definitions
from sitl.autopilot.params import (
    BYTEWISE,
    C_CAST,
    MAV_PARAM_TYPE_INT16,
    MAV_PARAM_TYPE_INT32,
    ParamError,
    ParamTable,
    decode_value,
    encode_value,
)
from sitl.autopilot.settings import settings_from_params

TABLES = [("px4", "quad"), ("px4", "plane"), ("ardupilot", "quad"), ("ardupilot", "plane")]


def _other_values(d) -> list[float]:
    """Valid values other than the default: a small integer range whole, else a few steps."""
    if d.param_type != 9 and d.maximum - d.minimum <= 16:
        values = [float(v) for v in range(int(d.minimum), int(d.maximum) + 1)]
    else:
        values = [d.default - 1, d.default + 1, (d.default + d.maximum) / 2, (d.default + d.minimum) / 2]
        if d.param_type != 9:
            values = [float(int(v)) for v in values]
    return [v for v in values if d.minimum <= v <= d.maximum and v != d.default]


ENABLERS = {"FS_LONG_ACTN": ("FS_GCS_ENABL", 1), "FS_LONG_TIMEOUT": ("FS_GCS_ENABL", 1)}


@pytest.mark.parametrize("dialect,vehicle", TABLES)
def test_every_listed_parameter_changes_the_autopilot_settings(dialect, vehicle):
    # A parameter a client can read but that nothing uses would lie about the vehicle.
    defs = param_definitions(dialect, vehicle)
    unused = []
    for d in defs:
        t = ParamTable(defs)
        if d.name in ENABLERS:  # some only matter once another one enables them
            t.set(*ENABLERS[d.name])
        base = settings_from_params(t, dialect, vehicle)
        changed = False
        for value in _other_values(d):
            t.set(d.name, value)
            changed = changed or settings_from_params(t, dialect, vehicle) != base
        if not changed:
            unused.append(d.name)
    assert unused == []


@pytest.mark.parametrize("dialect,vehicle", TABLES)
def test_the_names_clients_read_exist(dialect, vehicle):
    names = {d.name for d in param_definitions(dialect, vehicle)}
    if dialect == "px4":
        wanted = {
            "MIS_TAKEOFF_ALT",
            "RTL_RETURN_ALT",
            "COM_OF_LOSS_T",
            "COM_OBL_RC_ACT",
            "COM_DL_LOSS_T",
            "NAV_DLL_ACT",
        }
        if vehicle == "quad":
            wanted.add("MPC_XY_CRUISE")  # MAVSDK's get_maximum_speed
    else:
        wanted = {"SYSID_THISMAV", "SYSID_MYGCS", "GUID_TIMEOUT", "BATT_CAPACITY", "FENCE_ENABLE"}
        wanted |= (
            {"FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "WPNAV_SPEED", "RTL_ALT"}
            if vehicle == "quad"
            else {"FS_GCS_ENABL"}
        )
    assert wanted <= names


def test_the_two_wire_encodings():
    # PX4 puts an INT32's bytes in the float; ArduPilot casts the value.
    wire = encode_value(7, MAV_PARAM_TYPE_INT32, BYTEWISE)
    assert struct.pack("<f", wire) == struct.pack("<i", 7)
    assert decode_value(wire, MAV_PARAM_TYPE_INT32, BYTEWISE) == 7
    assert encode_value(7, MAV_PARAM_TYPE_INT16, C_CAST) == 7.0
    assert decode_value(7.0, MAV_PARAM_TYPE_INT16, C_CAST) == 7
    assert encode_value(2.5, 9, BYTEWISE) == 2.5


def test_bad_values_are_refused_with_the_reason():
    table = ParamTable(param_definitions("ardupilot", "quad"), C_CAST)
    with pytest.raises(ParamError, match="unknown parameter 'NOPE'"):
        table.set("NOPE", 1)
    with pytest.raises(ParamError, match=r"FS_GCS_ENABLE: 9 is outside \[0, 7\]"):
        table.set("FS_GCS_ENABLE", 9)
    with pytest.raises(ParamError, match="not an integer"):
        table.set("FS_GCS_ENABLE", 1.5)
    with pytest.raises(ParamError, match="not a finite number"):
        table.set("GUID_TIMEOUT", math.inf)
    assert table["FS_GCS_ENABLE"] == 0


def test_values_persist_in_a_parm_file_and_bad_lines_are_reported(tmp_path):
    path = tmp_path / "v1" / "params.parm"
    defs = param_definitions("px4", "quad")
    table = ParamTable(defs, BYTEWISE, path)
    table.set("MIS_TAKEOFF_ALT", 7.5)
    table.set("NAV_DLL_ACT", 2)
    assert "MIS_TAKEOFF_ALT 7.5" in path.read_text()
    again = ParamTable(defs, BYTEWISE, path)
    assert again["MIS_TAKEOFF_ALT"] == 7.5 and again["NAV_DLL_ACT"] == 2
    assert again.load_problems == []
    # A hand-edited file with mistakes: the good lines load, each bad one is reported, none is lost.
    path.write_text("MIS_TAKEOFF_ALT 9\nNOPE 1\nMPC_TILTMAX_AIR 500\ngarbage\n")
    edited = ParamTable(defs, BYTEWISE, path)
    assert edited["MIS_TAKEOFF_ALT"] == 9.0
    assert len(edited.load_problems) == 3
    assert any("params.parm:2" in p and "NOPE" in p for p in edited.load_problems)
    assert any("params.parm:3" in p and "outside" in p for p in edited.load_problems)
