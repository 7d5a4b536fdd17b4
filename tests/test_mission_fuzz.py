"""Mission input hardened (issue 14, item 8): whatever a mission file holds, `gcs validate` and
`gcs run` end in a valid mission or a MissionError whose every problem names a field path or the
file, never another exception, and in bounded time.

The fuzz takes the shipped missions (mission_files/) and applies seeded mutations: keys deleted,
duplicated or retyped; numbers made huge, NaN, infinite or negative; deep nesting; control
characters; binary junk; truncation; many unknown keys; YAML alias bombs. The limits themselves
(ranges, sizes) live in gcs/mission/fields.py and vehicles/yaml_files.py.
"""

from __future__ import annotations

import copy
import math
import random
import re
import time
from pathlib import Path

import pytest
import yaml

from gcs.mission.cli import validate_main
from gcs.mission.fields import MAX_ALT_M, MAX_DURATION_S, MAX_RANGE_M, MAX_SPEED_MPS
from gcs.mission.loader import MissionError, load_mission, parse_mission
from gcs.mission.schema import Mission

pytestmark = pytest.mark.faults  # the fault tier: ./scripts/test.sh -m faults

MISSIONS = sorted((Path(__file__).parent.parent / "mission_files").glob("*.yaml"))
SEED = 14
CASES_PER_MISSION = 16  # x 19 missions: ~300 cases
CASE_BOUND_S = 2.0  # stated bound per case (each takes ~10-50 ms; a 1 MiB file ~3 s is refused unread)
# "<field.path>: message" (dotted, list indices) or "(file): ..." / "(top level): ..."
PROBLEM = re.compile(r"^(\(file\)|\(top level\)|[^\s:][^\s]*): \S")

HUGE = [1e6, 1e9, 1e12, 1e30, 1e308, -1e9, -1e308, float("nan"), float("inf"), -float("inf"), -1.0, 0.0]
JUNK = [None, "text", [], {}, [1, 2], {"x": 1}, True, 10**400]


def _paths(node, path=()):
    """Every (path, value) in a plain data tree."""
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*path, k))
    elif isinstance(node, list):
        for k, v in enumerate(node):
            yield from _paths(v, (*path, k))


def _set(data, path, value):
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value


def _yaml(data) -> str:
    # libyaml's dumper (fast) to write the mutated files; the loader under test is the project's.
    return yaml.dump(data, Dumper=yaml.CSafeDumper, sort_keys=False, allow_unicode=True)


def _mutate(text: str, parsed: dict, rng: random.Random) -> str:
    """One seeded mutation of a mission's text (data-level mutations go through YAML again)."""
    data = copy.deepcopy(parsed)
    paths = [p for p, _ in _paths(data) if p]
    numbers = [p for p, v in _paths(data) if isinstance(v, (int, float)) and not isinstance(v, bool)]
    maps = [p for p, v in _paths(data) if isinstance(v, dict)]
    kind = rng.choice(
        ["delete", "duplicate", "retype", "number", "number", "nest", "control", "binary", "truncate",
         "unknown", "bomb", "text_junk"]
    )  # fmt: skip
    if kind == "delete":
        path = rng.choice(paths)
        node = data
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]
        return _yaml(data)
    if kind == "duplicate":  # the same key twice (a YAML error), at a random line
        lines = text.splitlines()
        k = rng.randrange(len(lines))
        return "\n".join([*lines[: k + 1], lines[k], *lines[k + 1 :]])
    if kind == "retype":
        _set(data, rng.choice(paths), rng.choice(JUNK))
        return _yaml(data).replace("null", "~") if rng.random() < 0.5 else _yaml(data)
    if kind == "number" and numbers:
        value = rng.choice(HUGE)
        _set(data, rng.choice(numbers), value)
        return _yaml(data)
    if kind == "nest":  # deep nesting, 5 to 5000 levels, flow or block style
        depth = rng.choice([5, 40, 1000, 5000])
        deep = "[" * depth + "1" + "]" * depth if rng.random() < 0.5 else "{a: " * depth + "1" + "}" * depth
        return text + f"\nplanner_extra: {deep}\n"
    if kind == "control":
        k = rng.randrange(len(text))
        return text[:k] + chr(rng.choice([0, 1, 7, 8, 0x0B, 0x0C, 0x1B, 0x7F, 0xFFFE])) + text[k:]
    if kind == "binary":
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
        k = rng.randrange(len(text))
        return text[:k] + junk.decode("latin-1") + text[k:]
    if kind == "truncate":
        return text[: rng.randrange(len(text))]
    if kind == "unknown" and maps:
        node = data
        for part in rng.choice(maps):
            node = node[part]
        for k in range(rng.choice([1, 50, 500])):
            node[f"zz_unknown_{k}"] = k
        return _yaml(data)
    if kind == "bomb":  # 10^6 values from a few lines (YAML aliases)
        lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
        lines += [f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 10)}]" for k in range(1, 6)]
        return text + "\n" + "\n".join(lines) + "\n"
    # text_junk: a random line replaced by a random mix of YAML punctuation
    lines = text.splitlines()
    lines[rng.randrange(len(lines))] = "".join(rng.choice(":-[]{}&*!|>'\"#%@` \t") for _ in range(20))
    return "\n".join(lines)


def _check_outcome(text: str, source: Path) -> str:
    """Validate; return "valid" or "refused" (after checking the problems); time-bounded."""
    start = time.perf_counter()
    try:
        parse_mission(text, source=str(source))
        outcome = "valid"
    except MissionError as err:
        assert err.problems, "a MissionError must list its problems"
        for problem in err.problems:
            assert PROBLEM.match(problem), f"problem names no field or file: {problem!r}"
        outcome = "refused"
    elapsed_s = time.perf_counter() - start
    assert elapsed_s < CASE_BOUND_S, f"took {elapsed_s:.1f} s (bound {CASE_BOUND_S} s)"
    return outcome


def test_mutated_mission_files_end_in_a_mission_or_a_clear_error():
    rng = random.Random(SEED)
    outcomes = {"valid": 0, "refused": 0}
    for path in MISSIONS:
        text = path.read_text(encoding="utf-8")
        parsed = yaml.load(text, Loader=yaml.CSafeLoader)
        for _ in range(CASES_PER_MISSION):
            mutated = _mutate(text, parsed, rng)
            outcomes[_check_outcome(mutated, path)] += 1
    # Most mutations break a mission; some (a deleted optional field, a 0 -> 1e6 margin) do not.
    assert outcomes["refused"] > 200, outcomes
    assert sum(outcomes.values()) == CASES_PER_MISSION * len(MISSIONS)


def _base() -> dict:
    return yaml.safe_load((MISSIONS[0].parent / "central_mpc_vee10.yaml").read_text(encoding="utf-8"))


@pytest.mark.parametrize(
    "path, value, limit",
    [
        (("takeoff_alt_m",), 1e6, MAX_ALT_M),  # the takeoff would wait ~23 days
        (("duration_s",), 1e12, MAX_DURATION_S),
        (("leader", "waypoints", 0, "ned_m", 0), 1e9, MAX_RANGE_M),
        (("vehicles", 0, "spawn_ned_m", 1), 1e308, MAX_RANGE_M),
        (("vehicles", 0, "spawn_ned_m", 2), -2e4, MAX_ALT_M),
        (("vehicles", 0, "limits"), {"max_speed_mps": 1e30}, MAX_SPEED_MPS),
        (("origin", "alt_m"), 1e7, MAX_ALT_M),
        (("environment",), {"wind_ned_mps": [500.0, 0.0, 0.0]}, MAX_SPEED_MPS),
    ],
)
def test_numbers_beyond_physical_ranges_are_refused_at_their_field(path, value, limit):
    data = _base()
    _set(data, path, value)
    with pytest.raises(MissionError) as err:
        parse_mission(_yaml(data), source=str(MISSIONS[0]))
    field = ".".join(map(str, path if not isinstance(value, dict) else (*path, next(iter(value)))))
    matching = [p for p in err.value.problems if p.startswith((field + ":", field + "."))]
    assert matching, err.value.problems
    assert "out of range" in matching[0] and f"{limit:g}" in matching[0], matching[0]


def test_a_list_beyond_the_item_limit_is_refused_before_validation():
    """300k waypoints took 138 s and 2 GB; 2500 are refused at their field, unvalidated."""
    data = _base()
    data["leader"]["waypoints"] = [{"t_s": float(k), "ned_m": [k % 100, 0.0, -5.0]} for k in range(2500)]
    with pytest.raises(MissionError) as err:
        parse_mission(yaml.dump(data, Dumper=yaml.CSafeDumper, default_flow_style=True), str(MISSIONS[0]))
    assert err.value.problems == ["leader.waypoints: 2500 entries; at most 2000 are allowed"]


def test_a_planner_gain_of_1e30_is_refused_by_the_catch_all():
    data = _base()
    numbers = [p for p, v in _paths(data["planner"]) if isinstance(v, float) and p]
    _set(data["planner"], numbers[0], 1e30)
    with pytest.raises(MissionError) as err:
        parse_mission(_yaml(data), source=str(MISSIONS[0]))
    field = ".".join(map(str, ("planner", *numbers[0])))
    assert any(p.startswith(field + ": 1e+30 is beyond") for p in err.value.problems), err.value.problems


def test_every_shipped_mission_is_within_the_limits():
    for path in MISSIONS:
        assert isinstance(load_mission(path), Mission), path


def test_the_json_schema_states_a_range_for_every_mission_number():
    """Every number of the mission's own sections (not a planner's) has a minimum and a maximum."""
    schema = Mission.model_json_schema()
    planner_defs = {name for name in schema["$defs"] if name.endswith("Config")}
    missing = []

    def walk(node, where):
        if isinstance(node, dict):
            if node.get("type") in ("number", "integer"):
                low = "minimum" in node or "exclusiveMinimum" in node
                high = "maximum" in node or "exclusiveMaximum" in node
                if not (low and high):
                    missing.append(where)
            for k, v in node.items():
                walk(v, f"{where}.{k}")
        elif isinstance(node, list):
            for k, v in enumerate(node):
                walk(v, f"{where}.{k}")

    for name, definition in schema["$defs"].items():
        if name not in planner_defs:
            walk(definition, name)
    walk(schema["properties"], "Mission")
    assert not missing, missing


@pytest.mark.parametrize(
    "content, message",
    [
        (b"name: x\n" + b"a: " + b"[" * 1200 + b"]" * 1200, "nested deeper than 32 levels"),
        (b"name: \x01x\n", "character #x01 at line 1, column 7"),
        (b"\x00\x01\x02binary", "character #x00 at line 1, column 1"),
        (b"name: \xff\xfe\n", "not UTF-8 text (byte 6)"),
        (b"description: " + b"x" * (1 << 20) + b"\n", "larger than the 1024 KiB limit"),
    ],
)
def test_validate_reports_file_problems_without_a_traceback(tmp_path, capsys, content, message):
    path = tmp_path / "m.yaml"
    path.write_bytes(content)
    assert validate_main(str(path)) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err


@pytest.mark.parametrize("airframe", ["/dev/zero", "big.yaml", "."])
def test_an_airframe_must_be_a_regular_file_under_the_size_limit(tmp_path, airframe):
    (tmp_path / "big.yaml").write_text("vehicle: quad\n" + "#" * (2 << 20) + "\n")
    data = _base()
    data["vehicles"][0]["airframe"] = airframe if airframe != "." else str(tmp_path) + "/"
    start = time.perf_counter()
    with pytest.raises(MissionError) as err:
        parse_mission(_yaml(data), source=str(tmp_path / "m.yaml"))
    assert time.perf_counter() - start < CASE_BOUND_S
    problem = next(p for p in err.value.problems if p.startswith("vehicles.0.airframe:"))
    expected = "larger than the 1024 KiB limit" if airframe == "big.yaml" else "not a regular file"
    assert expected in problem or (airframe == "." and "cannot read" in problem), problem


def test_nan_is_refused_like_a_huge_number():
    data = _base()
    data["duration_s"] = math.nan
    with pytest.raises(MissionError) as err:
        parse_mission(_yaml(data), source=str(MISSIONS[0]))
    assert any(p.startswith("duration_s: ") for p in err.value.problems), err.value.problems
