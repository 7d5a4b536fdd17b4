"""The vehicles' compiled hot path (vehicles/native.py): in use when built, the same bytes as the
interpreter, and never used once a source has changed."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from vehicles import native

ROOT = Path(__file__).resolve().parents[1]
# A scripted flight through the whole vehicle (tests/test_determinism.py), every byte it sends.
FLY = """
import hashlib, sys
sys.path.insert(0, "tests")
from test_determinism import fly
from vehicles import native
sent = fly(7)
print(native.status()[0], len(sent), hashlib.sha256(b"".join(d for _, d in sent)).hexdigest())
"""


def run_flight(native_on: bool) -> tuple[str, int, str]:
    env = dict(os.environ, FORMATION_GCS_NATIVE="1" if native_on else "0")
    out = subprocess.run(
        [sys.executable, "-c", FLY], cwd=ROOT, env=env, capture_output=True, text=True, check=True
    )
    in_use, count, digest = out.stdout.split()
    return in_use, int(count), digest


def test_the_compiled_build_is_in_use_where_a_compiler_is():
    in_use, why = native.status()
    if shutil.which("cc") or shutil.which("gcc"):
        assert in_use, f"scripts/bootstrap.sh builds it on a machine with a C compiler: {why}"
    else:
        assert not in_use and "off" in why


def test_compiled_and_interpreted_vehicles_send_the_same_bytes():
    compiled, interpreted = run_flight(True), run_flight(False)
    assert interpreted[0] == "False"
    if native.status()[0]:
        assert compiled[0] == "True"
    assert compiled[1:] == interpreted[1:]  # every datagram of a 25 s flight with wind and GPS noise
    assert compiled[1] > 1500


def test_a_changed_source_or_another_python_turns_the_build_off(tmp_path, monkeypatch):
    monkeypatch.setattr(native, "NATIVE_DIR", tmp_path)
    assert native._check() == (False, f"off (not built: no {tmp_path / native.STAMP})")
    digests = native.source_digests()
    stamp = {"python": sys.implementation.cache_tag, "modules": dict(digests)}
    (tmp_path / native.STAMP).write_text(json.dumps(stamp))
    assert native._check()[0]
    stamp["modules"]["vehicles/quadcopter.py"] = hashlib.sha256(b"an older source").hexdigest()
    (tmp_path / native.STAMP).write_text(json.dumps(stamp))
    in_use, why = native._check()
    assert not in_use and "stale: vehicles/quadcopter.py changed" in why
    stamp["modules"] = digests
    stamp["python"] = "cpython-0"
    (tmp_path / native.STAMP).write_text(json.dumps(stamp))
    assert native._check() == (False, f"off (built for cpython-0, this is {sys.implementation.cache_tag})")
    monkeypatch.setenv("FORMATION_GCS_NATIVE", "0")
    assert native._check() == (False, "off (FORMATION_GCS_NATIVE=0)")
