"""Every run of a sweep, validated before anything runs.

A run is a combination of one value per axis (and a seed): the base mission (a file or a
generated fleet) with the sweep's `set:` changes and the combination's values written at their
field paths, then validated like a mission file (gcs/mission/loader.py). Problems are collected
over the whole sweep and named at once: an axis path the mission schema does not have (with the
fields that exist there), a value the schema refuses (axis, value, field, reason), a
combination whose mission fails validation (the combination, field, reason).

Each run is keyed by its combination and the digest of its mission's content (the validated
mission's YAML, gcs/report_html.mission_yaml): resuming skips a key already recorded, and a
changed mission file makes every key new.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import re
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel

from gcs.mission.generated import grid_mission
from gcs.mission.loader import MissionError, load_mission, parse_mission
from gcs.mission.schema import Mission
from gcs.report_html import mission_yaml
from gcs.sweep.spec import N_VEHICLES, SweepError, SweepSpec

SEED = "seed"


@dataclass(frozen=True)
class RunTask:
    """One run: everything a worker (a local process or a Ray task) needs, picklable."""

    index: int
    key: str  # combination + mission digest: what resuming matches
    values: dict[str, Any]  # axis path -> value (and "seed")
    mission_yaml: str  # the validated mission, self-contained (paths resolved)
    simulator: str
    timeout_s: float
    retries: int
    n_vehicles: int


def plan_runs(spec: SweepSpec, base_dir: Path) -> list[RunTask]:
    """Every run of the sweep in order; SweepError naming every problem found."""
    problems: list[str] = []
    base_data, source = _base_data(spec, base_dir, 3, problems)
    if base_data is None:
        raise SweepError(problems)
    for path, value in spec.set.items():
        problems += [f"set.{path}: {p}" for p in _write(base_data, path, value)]
    if problems:
        raise SweepError(problems)
    base = _validate(base_data, source, "the base mission (with `set:`)", problems)
    if base is None:
        raise SweepError(problems)
    axes = {}
    for path, listed in spec.axes.items():
        bad = [] if path == N_VEHICLES else [f"axes.{path}: {p}" for p in _path_problems(base, path)]
        problems += bad
        if not bad:  # the values of an axis whose path is wrong cannot be checked: it is named
            axes[path] = listed
    seeds = spec.seed_list()
    if seeds is not None:
        axes = {SEED: list(seeds), **axes}

    # Each value alone first: a bad value is named by its axis, not by every combination holding it.
    for path, axis_values in axes.items():
        if path == SEED and len(axis_values) > 1:
            axis_values = [min(axis_values), max(axis_values)]  # the schema's seed range: its ends tell
        for k, value in enumerate(axis_values):
            mission_data = _data_for(spec, base_dir, {path: value}, base_data, problems)
            if mission_data is not None:
                where = f"axes.{path}[{k}] = {json.dumps(value)}"
                _validate(mission_data, source, where, problems)
    if problems:
        raise SweepError(problems)

    tasks: list[RunTask] = []
    names = list(axes)
    checked: dict[str, Mission | None] = {}
    for index, combo in enumerate(itertools.product(*(axes[n] for n in names))):
        values = dict(zip(names, combo))
        mission_data = _data_for(spec, base_dir, values, base_data, problems)
        if mission_data is None:
            continue
        # Validity does not depend on the seed (checked at its ends above): one validation per
        # combination of the other axes, the seed then written into the validated mission.
        rest = json.dumps({k: v for k, v in values.items() if k != SEED}, sort_keys=True)
        if rest not in checked:
            shown = ", ".join(f"{k} = {json.dumps(v)}" for k, v in values.items() if k != SEED)
            checked[rest] = _validate(mission_data, source, f"combination {{{shown}}}", problems)
        mission = checked[rest]
        if mission is None:
            continue
        if SEED in values:
            mission = mission.model_copy(update={"seed": values[SEED]})
        text = mission_yaml(mission)
        digest = hashlib.sha256(text.encode()).hexdigest()
        key = hashlib.sha256(
            (json.dumps(values, sort_keys=True) + digest + spec.simulator).encode()
        ).hexdigest()[:20]
        tasks.append(
            RunTask(
                index=index,
                key=key,
                values=values,
                mission_yaml=text,
                simulator=spec.simulator,
                timeout_s=spec.timeout_s,
                retries=spec.retries,
                n_vehicles=len(mission.vehicles),
            )
        )
    if problems:
        raise SweepError(problems)
    return tasks


def _base_data(spec: SweepSpec, base_dir: Path, n: int, problems: list[str]) -> tuple[dict | None, str]:
    if spec.generated is not None:
        try:
            return grid_mission(n, duration_s=spec.generated.duration_s, name=spec.name), ""
        except ValueError as exc:
            problems.append(f"generated: {exc}")
            return None, ""
    assert spec.mission is not None
    path = base_dir / spec.mission
    try:
        mission = load_mission(path)  # the file itself must be valid: its problems are its own
    except MissionError as err:
        problems += [f"mission ({path}): {p}" for p in err.problems]
        return None, str(path)
    # Validated, so relative paths are resolved: the data no longer depends on the file's place.
    return yaml.safe_load(mission_yaml(mission)), str(path)


def _data_for(
    spec: SweepSpec, base_dir: Path, values: dict[str, Any], base_data: dict, problems: list[str]
) -> dict | None:
    """The base mission's data with `set:` and these axis values written in."""
    if N_VEHICLES in values:
        n = values[N_VEHICLES]
        if not isinstance(n, int) or isinstance(n, bool):
            problems.append(f"axes.{N_VEHICLES}: {json.dumps(n)} is not a whole number of vehicles")
            return None
        data, _ = _base_data(spec, base_dir, n, problems)
        if data is None:
            problems[-1] = f"axes.{N_VEHICLES} = {n}: {problems[-1]}"
            return None
        for path, value in spec.set.items():
            _write(data, path, value)
    else:
        data = copy.deepcopy(base_data)
    for path, value in values.items():
        if path != N_VEHICLES:
            problems += [f"axes.{path} = {json.dumps(value)}: {p}" for p in _write(data, path, value)]
    return data


def _validate(data: dict, source: str, where: str, problems: list[str]) -> Mission | None:
    try:
        return parse_mission(yaml.safe_dump(data, sort_keys=False), source=source)
    except MissionError as err:
        problems += [f"{where}: {_no_line(p)}" for p in err.problems]
        return None


def _no_line(problem: str) -> str:
    """Drop the loader's "(line N)": it is a line of the generated text, not of any file."""
    return re.sub(r" \(line \d+\)", "", problem)


def _write(data: dict, path: str, value: Any) -> list[str]:
    """Write value at the dotted path (list items by index), creating mappings on the way."""
    parts = path.split(".")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                return [f"{'.'.join(parts[:depth])} has {len(node)} items: no item {part}"]
            node = node[int(part)]
        elif isinstance(node, dict):
            node = node.setdefault(part, {})
        else:
            return [f"{'.'.join(parts[: depth + 1])}: not a mapping or a list"]
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            return [f"{'.'.join(parts[:-1])} has {len(node)} items: no item {last}"]
        node[int(last)] = copy.deepcopy(value)
    elif isinstance(node, dict):
        node[last] = copy.deepcopy(value)
    else:
        return [f"{'.'.join(parts[:-1])}: not a mapping or a list"]
    return []


def _path_problems(mission: Mission, path: str) -> list[str]:
    """Does the mission schema have this field (for this mission's planner, vehicles, ...)?"""
    value: Any = mission
    annotation: Any = Mission
    parts = path.split(".")
    for depth, part in enumerate(parts):
        here = ".".join(parts[:depth]) or "the mission"
        model = type(value) if isinstance(value, BaseModel) else _model_of(annotation)
        if model is not None:
            fields = model.model_fields
            if part not in fields:
                close = difflib.get_close_matches(part, list(fields), n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                return [f"no field {part!r} in {here}{hint}; its fields: {', '.join(fields)}"]
            annotation = fields[part].annotation
            value = getattr(value, part, None) if isinstance(value, BaseModel) else None
        elif isinstance(value, dict):
            if part not in value:
                return [f"no key {part!r} in {here}; its keys: {', '.join(map(str, value))}"]
            value, annotation = value[part], None
        elif isinstance(value, list | tuple):
            if not part.isdigit() or int(part) >= len(value):
                return [f"{here} has {len(value)} items: no item {part!r}"]
            value, annotation = value[int(part)], None
        else:
            return [f"{here} is a value ({type(value).__name__}), it has no field {part!r}"]
    return []


def _model_of(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model an annotation holds (X, X | None, Annotated[X, ...]), if one."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _model_of(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        models = [m for a in typing.get_args(annotation) if (m := _model_of(a)) is not None]
        return models[0] if len(models) == 1 else None
    return None
