"""Entry points behind `python -m gcs validate FILE` and `python -m gcs schema`."""

from __future__ import annotations

import json
import sys

from gcs.mission.loader import MissionError, load_mission, mission_json_schema


def validate_main(path: str) -> int:
    """Print every problem of a mission file (stderr, prefixed by the file name), or "ok"."""
    try:
        load_mission(path)
    except MissionError as exc:
        for problem in exc.problems:
            print(f"{path}: {problem}", file=sys.stderr)
        return 1
    print("ok")
    return 0


def schema_main() -> int:
    """Print the mission JSON Schema (e.g. for yaml-language-server in an editor)."""
    print(json.dumps(mission_json_schema(), indent=2))
    return 0
