"""`python -m gcs replay RUN_DIR`: a finished run shown again from its directory's logs (gcs/replay.py),
and what it does with a directory it cannot show whole.

One short run is flown as a user runs it (`python -m gcs run --headless`, lockstep, the DMPC Case 1
quads for 4 s of formation); the replay source is read from its directory and compared with what
the run itself wrote (trace.npz, report.json); then copies of the directory are damaged: a missing,
cut or foreign log is refused naming the file and why, or replayed up to the damage with a warning,
and the command never prints a traceback. (The replay in a browser: tests/test_browser.py.)
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import free_udp_ports

from gcs.__main__ import main
from gcs.replay import TLOG_FILE, ReplayRefused, load_replay
from gcs.replay_log import REPLAY_LOG_FILE
from gcs.report_html import load_trace
from mavproto.codec import new_mavlink
from mavproto.tlog import TlogWriter

pytestmark = pytest.mark.integration
MISSION = Path(__file__).resolve().parents[1] / "mission_files" / "dmpc2022_case1_straight_quads.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("replay")
    data = yaml.safe_load(MISSION.read_text())
    data["duration_s"] = 4.0  # our choice: a short formation is enough to replay
    path = tmp / "mission.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    d = tmp / "run"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(path), "--headless", "--base-port", str(free_udp_ports(4)),
        "--speedup", "max", "--log-dir", str(d),
    ]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert run.returncode in (0, 1), run.stdout + run.stderr
    return d


def copy_of(run_dir: Path, tmp_path: Path) -> Path:
    d = tmp_path / "copy"
    shutil.copytree(run_dir, d)
    return d


def replay_cli(d: Path, capsys) -> tuple[int, str]:
    code = main(["replay", str(d), "--port", "0"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, err


def test_the_replay_shows_the_run_as_the_gcs_saw_it(run_dir):
    source = load_replay(run_dir)
    assert source.warnings == []
    assert source.operator is None  # nothing to command
    report = json.loads((run_dir / "report.json").read_text())
    truth = load_trace(run_dir / "trace.npz")
    # The whole run: from connecting to done; the formation's mission time as the run flew it.
    source.seek(source.start_s)
    assert source.status.phase == "connecting" and all(v.position_ned_m is None for v in source.fleet)
    formation_s = next(t for t, phase in source._phases if phase == "formation")
    source.seek(formation_s + 2.0)
    assert source.status.phase == "formation"
    assert source.status.mission_time_s == pytest.approx(2.0, abs=0.11)
    k = len(source.trace.t_s) - 1  # the plots see the run's own truth samples up to now
    assert source.trace.t_s == truth.t_s[: k + 1]
    for v, p in zip(source.fleet, truth.truth_ned_m[k], strict=True):  # the fleet where it was
        assert v.mode == "OFFBOARD" and v.armed
        assert np.linalg.norm(v.truth_position_ned_m - p) < 1.0, v.id
    plans = source.planner_info.predicted_ned_m  # the planner's predictions, drawn as plans
    assert set(plans) == set(source.ids) and all(p.shape[1] == 3 and len(p) >= 2 for p in plans.values())
    assert any("phase: formation" in e for e in source.status.events)
    # The end: landed, and the whole trace.
    source.seek(source.end_s)
    assert source.status.phase == "done"
    assert len(source.trace.t_s) == len(truth.t_s)
    assert [not v.armed for v in source.fleet] == [not v["armed"] for v in report["vehicles"]]
    # Back again: rebuilt from the start, as it was.
    source.seek(formation_s + 2.0)
    assert source.status.phase == "formation" and len(source.trace.t_s) == k + 1
    assert all(v.armed for v in source.fleet)


def test_a_run_without_its_report_files_replays_from_its_logs(run_dir, tmp_path):
    d = copy_of(run_dir, tmp_path)
    (d / "trace.npz").unlink()
    (d / "mission.yaml").unlink()
    source = load_replay(d)
    assert any("trace.npz: missing" in w for w in source.warnings)
    truth = load_trace(run_dir / "trace.npz")  # every sample but the run's last, to the millimetre
    assert len(source.full_trace.t_s) == len(truth.t_s) - 1
    for a, b in zip(source.full_trace.truth_ned_m, truth.truth_ned_m, strict=False):
        assert np.nanmax(np.abs(a - b)) < 1e-3


def test_a_missing_directory_or_log_is_refused_naming_it(run_dir, tmp_path, capsys):
    code, err = replay_cli(tmp_path / "nowhere", capsys)
    assert code == 2 and "nowhere: no such run directory" in err
    for name in (REPLAY_LOG_FILE, TLOG_FILE):
        d = copy_of(run_dir, tmp_path / name)
        (d / name).unlink()
        code, err = replay_cli(d, capsys)
        assert code == 2 and f"{d / name}: missing" in err, err


def test_a_foreign_log_is_refused_naming_it_and_why(run_dir, tmp_path, capsys):
    d = copy_of(run_dir, tmp_path)
    (d / REPLAY_LOG_FILE).write_text('{"format": "something else"}\n')
    code, err = replay_cli(d, capsys)
    assert code == 2 and f"{d / REPLAY_LOG_FILE}: its first line is not a gcs-replay header" in err
    d = copy_of(run_dir, tmp_path / "b")
    (d / TLOG_FILE).write_bytes(b"not a telemetry log at all\n" * 10)
    code, err = replay_cli(d, capsys)
    assert code == 2 and f"{d / TLOG_FILE}: not a telemetry log (.tlog)" in err
    d = copy_of(run_dir, tmp_path / "c")  # a valid tlog of other vehicles (system id 42)
    (d / TLOG_FILE).unlink()
    mav = new_mavlink(42, 1)
    with TlogWriter(d / TLOG_FILE) as log:
        for _ in range(5):
            log.write(mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav))
    code, err = replay_cli(d, capsys)
    assert code == 2 and "no frame from the mission's vehicles (system ids [1, 2, 3, 4])" in err


def test_cut_logs_are_replayed_up_to_the_cut_with_a_warning(run_dir, tmp_path, capsys):
    d = copy_of(run_dir, tmp_path)
    whole = load_replay(run_dir)
    tlog = (d / TLOG_FILE).read_bytes()
    (d / TLOG_FILE).write_bytes(tlog[: len(tlog) // 2 + 5])  # mid-record
    text = (d / REPLAY_LOG_FILE).read_text()
    lines = text.splitlines(keepends=True)
    (d / REPLAY_LOG_FILE).write_text("".join(lines[: len(lines) * 2 // 3]) + lines[len(lines) * 2 // 3][:20])
    source = load_replay(d)
    assert any(f"{d / TLOG_FILE}: cut short at byte" in w for w in source.warnings), source.warnings
    assert any(
        f"{d / REPLAY_LOG_FILE}: line {len(lines) * 2 // 3 + 1} is cut short" in w for w in source.warnings
    )
    assert source.end_s < whole.end_s
    source.seek(source.end_s)  # shown up to the damage
    assert any(v.position_ned_m is not None for v in source.fleet)


def test_a_bad_speed_or_an_empty_directory_is_refused(run_dir, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["replay", str(run_dir), "--speed", "0"])
    assert "give a number > 0" in capsys.readouterr().err
    # ReplayRefused carries the file and the reason for callers other than the command line.
    with pytest.raises(ReplayRefused) as err:
        load_replay(tmp_path)
    assert err.value.path == tmp_path / REPLAY_LOG_FILE and "missing" in err.value.reason
