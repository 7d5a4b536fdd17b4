"""Compile the vehicles' hot path with mypyc into <venv>/native (see vehicles/native.py).

    .venv/bin/python scripts/build_native.py [--if-stale]

Works on a copy of the sources (the tree itself never holds compiled files, so an edited
source can never run stale: vehicles/native.py compares the stamp with the sources at import).
Needs a C compiler; without one it says so and the pure Python runs (slower, same numbers).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vehicles import native  # noqa: E402

PACKAGES = ("vehicles", "sitl", "mavproto")  # what the compiled modules import (mypy reads them)


def up_to_date() -> bool:
    try:
        stamp = json.loads((native.NATIVE_DIR / native.STAMP).read_text())
    except (OSError, ValueError):
        return False
    return (
        stamp.get("python") == sys.implementation.cache_tag
        and stamp.get("modules") == native.source_digests()
    )


def build() -> int:
    digests = native.source_digests()
    with tempfile.TemporaryDirectory(prefix="native-build-") as tmp:
        work = Path(tmp)
        for pkg in PACKAGES:
            shutil.copytree(ROOT / pkg, work / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
        log = native.NATIVE_DIR.parent / "native-build.log"
        cmd = [sys.executable, "-m", "mypyc", "--ignore-missing-imports", *native.MODULES]
        with open(log, "w") as out:
            done = subprocess.run(cmd, cwd=work, stdout=out, stderr=subprocess.STDOUT)
        if done.returncode != 0:
            tail = log.read_text(errors="replace").strip().splitlines()[-5:]
            print(
                f"build_native: mypyc failed (exit {done.returncode}); the vehicles run as pure Python. "
                f"Log: {log}\n  " + "\n  ".join(tail),
                file=sys.stderr,
            )
            return 1
        fresh = native.NATIVE_DIR.with_name("native.new")
        shutil.rmtree(fresh, ignore_errors=True)
        fresh.mkdir(parents=True)
        for so in work.rglob("*.so"):
            if "build" in so.relative_to(work).parts:
                continue
            target = fresh / so.relative_to(work)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(so, target)
        stamp = {"python": sys.implementation.cache_tag, "modules": digests}
        (fresh / native.STAMP).write_text(json.dumps(stamp, indent=2) + "\n")
        shutil.rmtree(native.NATIVE_DIR, ignore_errors=True)
        fresh.rename(native.NATIVE_DIR)
    print(f"build_native: compiled {len(native.MODULES)} modules into {native.NATIVE_DIR}", file=sys.stderr)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--if-stale", action="store_true", help="do nothing when the build matches the sources")
    ap.add_argument("--check", action="store_true", help="with --if-stale: exit 1 when a build is due")
    args = ap.parse_args()
    if args.if_stale and up_to_date():
        return 0
    if args.check:
        return 1
    try:
        import mypyc  # noqa: F401
    except ImportError:
        print("build_native: mypyc is not installed (pip install mypy); the vehicles run as pure Python",
              file=sys.stderr)  # fmt: skip
        return 1
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        print("build_native: no C compiler (cc/gcc); the vehicles run as pure Python", file=sys.stderr)
        return 1
    return build()


if __name__ == "__main__":
    sys.exit(main())
