"""Load a mission file: YAML text -> validated Mission, or every problem at once.

Each problem reads "<field.path>: <message>" with dotted paths and list indices
(`vehicles.1.spawn_ned_m: ...`), plus the YAML line when it can be found, so a user fixes a
whole file in one pass. Nothing downstream ever sees an unvalidated mission.
"""

from __future__ import annotations

import copy
import difflib
import functools
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError
from pydantic_core import ErrorDetails
from yaml.nodes import MappingNode, Node, SequenceNode

from gcs.mission.checks import cross_field_problems
from gcs.mission.fields import MAX_ITEMS, MAX_NODES, MAX_NUMBER, UNION_TAGS, Loc
from gcs.mission.schema import CROSS_FIELD_ERROR, Mission
from vehicles.yaml_files import MAX_YAML_BYTES, UniqueKeyLoader, read_text_bounded

FILE = "(file)"
TOP_LEVEL = "(top level)"


class MissionError(Exception):
    """An invalid mission file; `problems` holds one "<field.path>: <message>" per problem."""

    def __init__(self, problems: list[str], source: str = ""):
        self.problems = list(problems)
        self.source = source
        where = f" in {source}" if source else ""
        super().__init__(f"{len(self.problems)} problem(s){where}:\n" + "\n".join(self.problems))


def load_mission(path: str | os.PathLike) -> Mission:
    """Read and validate a mission file; raise MissionError listing every problem."""
    path = Path(path)
    try:
        # Bounded: at most MAX_YAML_BYTES + 1 bytes are read, whatever the file is.
        text = read_text_bounded(path, MAX_YAML_BYTES, regular_only=False)
    except FileNotFoundError:
        raise MissionError([f"{FILE}: no such file: {path}"], str(path)) from None
    except UnicodeDecodeError as exc:
        raise MissionError([f"{FILE}: not UTF-8 text (byte {exc.start})"], str(path)) from None
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise MissionError([f"{FILE}: cannot read {path}: {reason}"], str(path)) from None
    return parse_mission(text, source=str(path))


def parse_mission(text: str, source: str = "") -> Mission:
    """Validate mission YAML given as text (what load_mission does after reading the file)."""
    if len(text) > MAX_YAML_BYTES:
        raise MissionError([f"{FILE}: larger than the {MAX_YAML_BYTES // 1024} KiB limit"], source)
    loader = None
    try:
        loader = UniqueKeyLoader(text)  # reads the whole text: a control character fails here
        root = loader.get_single_node()
        data = None if root is None else loader.construct_document(root)
    except yaml.MarkedYAMLError as exc:
        raise MissionError([_yaml_problem(exc)], source) from None
    except yaml.reader.ReaderError as exc:
        raise MissionError([_reader_problem(exc, text)], source) from None
    except yaml.YAMLError as exc:
        raise MissionError([f"{FILE}: YAML error: {exc}"], source) from None
    finally:
        if loader is not None:
            loader.dispose()
    if data is None:
        raise MissionError([f"{FILE}: the file is empty (no YAML document)"], source)
    if not isinstance(data, Mapping):
        kind = "a list" if isinstance(data, list) else f"a {type(data).__name__}"
        raise MissionError(
            [f"{TOP_LEVEL}: a mission must be a mapping of fields (name: ...), got {kind}"], source
        )
    oversized, huge = _oversized(data)
    if oversized:
        # Too many entries: refuse before validation, whose time and memory grow with them.
        raise MissionError(oversized, source)
    try:
        # Paths in the file (an airframe of the user's own) are relative to the file.
        base_dir = Path(source).parent if source else Path.cwd()
        mission = Mission.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as exc:
        problems = _problems(exc, data, root)
        # A huge number the field's own range already refused is not reported twice.
        reported = {p.split(": ", 1)[0] for p in problems}
        raise MissionError(
            problems + [p for p in huge if p.split(": ", 1)[0] not in reported], source
        ) from None
    if huge:
        raise MissionError(huge, source)  # e.g. a planner gain of 1e30: no field range refused it
    return mission


def _expanded_size(value: Any, memo: dict[int, int]) -> int:
    """Values in `value` with every alias expanded, in time linear in the distinct values (an
    alias is the same Python object; the composer bounds the recursion at MAX_YAML_DEPTH)."""
    if isinstance(value, Mapping):
        children: Any = value.values()
    elif isinstance(value, list):
        children = value
    else:
        return 1
    if id(value) not in memo:
        memo[id(value)] = 1 + sum(_expanded_size(child, memo) for child in children)
    return memo[id(value)]


def _reader_problem(exc: yaml.reader.ReaderError, text: str) -> str:
    """A character YAML does not allow (control characters, NUL from binary junk), with its line."""
    position = exc.position if isinstance(exc.position, int) else 0
    line = text.count("\n", 0, position) + 1
    column = position - (text.rfind("\n", 0, position) + 1) + 1
    code = exc.character if isinstance(exc.character, int) else ord(str(exc.character)[:1] or "?")
    return (
        f"{FILE}: character #x{code:02x} at line {line}, column {column} is not allowed in YAML "
        "(control characters and binary data are not text)"
    )


def _oversized(data: Mapping) -> tuple[list[str], list[str]]:
    """Problems of size, found by one bounded walk: (a list or mapping longer than MAX_ITEMS or
    more than MAX_NODES values in all, as YAML aliases can repeat a list exponentially without
    the file growing; numbers beyond MAX_NUMBER, whatever the field: the catch-all for fields
    without a physical range of their own, such as a planner's gains)."""
    if _expanded_size(data, {}) > MAX_NODES:
        return [f"{FILE}: more than {MAX_NODES} values (after expanding YAML aliases)"], []
    problems: list[str] = []
    huge: list[str] = []
    stack: list[tuple[Loc, Any]] = [((), data)]
    while stack:
        loc, value = stack.pop()
        where = ".".join(map(str, loc)) or TOP_LEVEL
        if isinstance(value, Mapping):
            items: Any = value.items()
        elif isinstance(value, list):
            items = enumerate(value)
        else:
            if isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) > MAX_NUMBER:
                shown = (
                    f"{value:.6g}"
                    if isinstance(value, float) or value.bit_length() < 1000
                    else "a huge integer"
                )
                huge.append(
                    f"{where}: {shown} is beyond any number a mission holds (at most {MAX_NUMBER:g} "
                    "in size; positions, times and speeds have tighter ranges)"
                )
            continue
        if len(value) > MAX_ITEMS:
            problems.append(f"{where}: {len(value)} entries; at most {MAX_ITEMS} are allowed")
            continue
        stack.extend(((*loc, k), v) for k, v in items)
    return problems, huge


def mission_json_schema() -> dict:
    """JSON Schema of a mission file, for editors (e.g. yaml-language-server)."""
    return copy.deepcopy(_schema())


@functools.cache
def _schema() -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **Mission.model_json_schema()}


def _yaml_problem(exc: yaml.MarkedYAMLError) -> str:
    mark = exc.problem_mark or exc.context_mark
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    context = f" ({exc.context})" if exc.context else ""
    # A constructor error (duplicate key, forbidden tag) is valid syntax but unusable YAML.
    # So is nesting beyond MAX_YAML_DEPTH (a ComposerError).
    unusable = (yaml.constructor.ConstructorError, yaml.composer.ComposerError)
    kind = "YAML error" if isinstance(exc, unusable) else "YAML syntax error"
    return f"{FILE}: {kind}{where}: {exc.problem}{context}"


def _problems(exc: ValidationError, data: Mapping, root: Node | None) -> list[str]:
    found: list[tuple[Loc, str]] = []
    cross: list[tuple[Loc, str]] | None = None
    for err in exc.errors():
        if err["type"] == CROSS_FIELD_ERROR:
            cross = err["ctx"]["problems"]
        else:
            found.append(_field_problem(err, data))
    # With field errors the model-level checks never ran; run them on the raw data instead.
    found.extend(cross if cross is not None else cross_field_problems(data))
    keys: dict[int, dict[str, tuple[Node, Node]]] = {}  # the mappings' keys, indexed once
    lines = [_line_of(root, loc, keys) for loc, _ in found]
    order = sorted(range(len(found)), key=lambda k: (lines[k] is None, lines[k] or 0, k))
    problems: dict[str, None] = {}  # ordered set: a problem found twice is reported once
    for k in order:
        loc, message = found[k]
        text = f"{'.'.join(map(str, loc)) or TOP_LEVEL}: {message}"
        text += f" (line {lines[k]})" if lines[k] else ""
        problems.setdefault(text)
    return list(problems)


def _field_problem(err: ErrorDetails, data: Mapping) -> tuple[Loc, str]:
    loc = _data_path(err["loc"], data)
    kind, ctx = err["type"], err.get("ctx") or {}
    if kind == "extra_forbidden":
        return loc, _unknown_field(loc, data)
    if kind == "missing":
        return loc, "missing required field"
    if kind == "union_tag_invalid":
        return (*loc, "type"), f"unknown type {ctx.get('tag')!r}; available: {ctx.get('expected_tags')}"
    if kind == "union_tag_not_found":
        return (*loc, "type"), "missing required field"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return loc, f"expected a mapping (key: value), got {_kind(err.get('input'))}"
    return loc, err["msg"].removeprefix("Value error, ")


def _kind(value: Any) -> str:
    return {list: "a list", str: "a string", type(None): "nothing"}.get(type(value), type(value).__name__)


def _data_path(loc: tuple, data: Any) -> Loc:
    """Pydantic's loc minus what is not in the file: union tags and the "[key]" marker.

    A discriminated union inserts the input's `type` right after the union's own path; walking
    the raw data tells such a tag from a real key. The graph union uses its own tag names.
    """
    path: list[str | int] = []
    node: Any = data
    absent = object()  # below a missing field
    for k, part in enumerate(loc):
        if part == "[key]" or part in UNION_TAGS:
            continue
        if node is absent:
            path.append(part)
        elif isinstance(node, Mapping):
            # A tag, unless it is the last part and a real key (a model-level error of a union
            # member ends in its tag: `planner.mmpc` means the planner itself).
            if node.get("type") == part and (k < len(loc) - 1 or part not in node):
                continue
            path.append(part)
            node = node[part] if part in node else absent
        elif isinstance(node, (list, tuple)) and isinstance(part, int):
            path.append(part)
            node = node[part] if 0 <= part < len(node) else absent
        elif not isinstance(node, (list, tuple)):
            break  # below a scalar only union tags remain
    return tuple(path)


def _unknown_field(loc: Loc, data: Mapping) -> str:
    allowed = _allowed_keys(loc[:-1], data)
    close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
    if close:
        return f"unknown field (did you mean {close[0]!r}?)"
    return f"unknown field; allowed here: {', '.join(allowed)}" if allowed else "unknown field"


def _allowed_keys(loc: Loc, data: Any) -> list[str]:
    """Field names the schema allows at `loc` (for typo suggestions)."""
    schema = _schema()
    node, raw = schema, data
    for part in loc:
        node = _resolve(node, raw, schema["$defs"])
        if isinstance(part, str) and part in node.get("properties", {}):
            node = node["properties"][part]
        elif isinstance(part, str) and isinstance(node.get("additionalProperties"), dict):
            node = node["additionalProperties"]
        elif isinstance(part, int) and isinstance(node.get("items"), dict):
            node = node["items"]
        else:
            return []
        raw = raw.get(part) if isinstance(raw, Mapping) else None
    return list(_resolve(node, raw, schema["$defs"]).get("properties", {}))


def _resolve(node: dict, raw: Any, defs: dict) -> dict:
    """Follow $ref and pick the union member matching the data's `type`."""
    for _ in range(8):
        if "$ref" in node:
            node = defs[node["$ref"].rsplit("/", 1)[-1]]
            continue
        options = [o for o in node.get("oneOf", node.get("anyOf", [])) if "$ref" in o or "properties" in o]
        if not options:
            break
        members = [_resolve(o, raw, defs) for o in options]
        tag = raw.get("type") if isinstance(raw, Mapping) else None
        matching = [m for m in members if m.get("properties", {}).get("type", {}).get("const") == tag]
        node = (matching or members)[0]
    return node


def _line_of(root: Node | None, loc: Loc, keys: dict[int, dict[str, tuple[Node, Node]]]) -> int | None:
    """1-based line of the deepest YAML node on `loc` (None if not even the first key exists).

    `keys` caches each mapping's key index (by node id): one problem per key of a 40k-key
    mapping must not scan the mapping 40k times."""
    node, line = root, None
    for part in loc:
        if isinstance(node, MappingNode):
            index = keys.get(id(node))
            if index is None:
                index = keys[id(node)] = {}
                for k, v in node.value:
                    index.setdefault(str(k.value), (k, v))  # the first, as the scan did
            match = index.get(str(part))
            if match is None:
                break
            line, node = match[0].start_mark.line + 1, match[1]
        elif isinstance(node, SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value):
            node = node.value[part]
            line = node.start_mark.line + 1
        else:
            break
    return line
