"""The vehicles' hot path compiled to C with mypyc, used when it matches the sources exactly.

A vehicle spends most of its CPU in the 400 Hz tick: rigid body, controller, battery,
navigation. Those modules are plain typed Python; `scripts/build_native.py` (run by
scripts/bootstrap.sh) compiles them with mypyc into `<venv>/native/`, with a stamp holding the
SHA-256 of every source it compiled. A package that has compiled modules calls
`extend_package_path` from its `__init__`: when the stamp matches the sources on disk, the
compiled modules are found before the sources; when any source changed (or no build exists),
nothing changes and the pure Python runs. The two compute the same numbers
(tests/test_native.py flies a scripted scenario both ways and compares every byte sent).

FORMATION_GCS_NATIVE=0 in the environment turns it off.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NATIVE_DIR = Path(sys.prefix) / "native"
STAMP = "STAMP.json"
# What scripts/build_native.py compiles: the per-tick path of quads and planes.
MODULES = (
    "vehicles/frames.py",
    "vehicles/quadcopter.py",
    "vehicles/battery.py",
    "vehicles/environment.py",
    "vehicles/sensors.py",
    "vehicles/estimator.py",
    "vehicles/onboard_navigation.py",
    "vehicles/simulated_quad.py",
    "vehicles/control/setpoint.py",
    "vehicles/control/pid.py",
    "sitl/autopilot/airframes.py",
    "sitl/autopilot/settings.py",
    "sitl/autopilot/commander.py",
)

_state: tuple[bool, str] | None = None  # (in use, why not)


def source_digests(root: Path = ROOT) -> dict[str, str]:
    return {m: hashlib.sha256((root / m).read_bytes()).hexdigest() for m in MODULES}


def status() -> tuple[bool, str]:
    """(whether the compiled modules are in use, what to say about it)."""
    global _state
    if _state is None:
        _state = _check()
    return _state


def _check() -> tuple[bool, str]:
    if os.environ.get("FORMATION_GCS_NATIVE", "1") == "0":
        return False, "off (FORMATION_GCS_NATIVE=0)"
    stamp_path = NATIVE_DIR / STAMP
    if not stamp_path.exists():
        return False, f"off (not built: no {stamp_path})"
    try:
        stamp = json.loads(stamp_path.read_text())
        if stamp.get("python") != sys.implementation.cache_tag:
            return False, f"off (built for {stamp.get('python')}, this is {sys.implementation.cache_tag})"
        built = stamp["modules"]
        current = source_digests()
    except (OSError, ValueError, KeyError) as err:
        return False, f"off (unreadable build stamp {stamp_path}: {err})"
    stale = sorted(m for m in MODULES if built.get(m) != current[m])
    if stale:
        return False, f"off (stale: {', '.join(stale)} changed since the build; run scripts/build_native.py)"
    return True, f"on ({len(MODULES)} modules compiled with mypyc, {NATIVE_DIR})"


def extend_package_path(package_path: list[str], package: str) -> None:
    """From a package's __init__: put its compiled modules first, if they are current."""
    in_use, _ = status()
    if not in_use:
        return
    if str(NATIVE_DIR) not in sys.path:
        sys.path.insert(0, str(NATIVE_DIR))  # mypyc's shared library is a top-level module
    compiled = NATIVE_DIR / package.replace(".", "/")
    if compiled.is_dir() and str(compiled) not in package_path:
        package_path.insert(0, str(compiled))
