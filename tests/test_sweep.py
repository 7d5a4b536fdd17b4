"""`gcs sweep` (issue 18): a small sweep on the local pool and on a real local Ray cluster,
runs that raise or hang, resuming, and bad sweep files refused with every problem named.

The batch sweep is 8 runs (2 seeds x 2 fleet sizes x 2 planner gains of the generated grid
mission, with GPS noise so the seed matters), the SITL sweep 2 runs over MAVLink in lockstep;
both are short (a few seconds of mission) to keep the suite's time.
"""

from __future__ import annotations

import shutil
import socket
import sys
import time
from pathlib import Path

import pytest
import yaml

from gcs.__main__ import main
from gcs.mission.loader import parse_mission
from gcs.sim.batch import simulate
from gcs.sweep.cli import run_sweep
from gcs.sweep.expand import plan_runs
from gcs.sweep.results import RUNS_FILE
from gcs.sweep.run_ray import RayUnavailable, check_address
from gcs.sweep.spec import SweepError, parse_sweep

MISSIONS = Path(__file__).resolve().parents[1] / "mission_files"
NOISE = {"horizontal_sigma_m": 0.5, "vertical_sigma_m": 0.5}

BATCH = {
    "name": "small_batch",
    "generated": {"kind": "grid", "duration_s": 3.0},
    "simulator": "batch",
    "set": {"environment.gps_noise": NOISE, "criteria": {"min_separation_m": 3.0}, "takeoff_alt_m": 2.0},
    "seeds": {"start": 0, "count": 2},
    "axes": {"n_vehicles": [2, 3], "planner.k_f": [-0.2, -0.5]},
    "metrics": ["min_separation_m", "max_speed_fleet_mps"],
    "timeout_s": 120,
}
SITL = {**BATCH, "name": "small_sitl", "simulator": "sitl", "axes": {"n_vehicles": [2]}}


def quiet(_msg: str) -> None:
    pass


def sweep(data: dict, out: Path, **kw):
    return run_sweep(parse_sweep(yaml.safe_dump(data)), out.parent, out, workers=2, log=quiet, **kw)


def running_workers(out_dir: Path) -> list[int]:
    """Processes still running a mission of this sweep (their command line names its file)."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and str(out_dir).encode() in (proc / "cmdline").read_bytes():
                pids.append(int(proc.name))
        except OSError:
            continue
    return pids


def comparable(rows: list[dict]) -> list[dict]:
    """The rows without what differs between two flights of one run: the wall time."""
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep_local")
    return sweep(BATCH, root / "batch"), sweep(SITL, root / "sitl")


@pytest.mark.integration  # the sweep flies SITL runs over MAVLink
def test_small_sweep_on_the_local_pool_flies_every_combination_and_writes_table_summary_report(local):
    batch, sitl = local
    assert len(batch.rows) == 8 and len(sitl.rows) == 2
    for result in (batch, sitl):
        assert [r["status"] for r in result.rows] == ["ok"] * len(result.rows), result.rows
        header = (result.out_dir / "results.csv").read_text().splitlines()[0].split(",")
        assert {"axis:seed", "axis:n_vehicles", "min_separation_m", "held:min_separation_m"} <= set(header)
        assert len((result.out_dir / "results.csv").read_text().splitlines()) == len(result.rows) + 1
        page = (result.out_dir / "sweep.html").read_text()
        assert "data:image/png;base64," in page and "http" not in page
    combos = {(r["axis:seed"], r["axis:n_vehicles"], r["axis:planner.k_f"]) for r in batch.rows}
    assert len(combos) == 8
    # Each row is its run's report: the same numbers as the batch simulator flying that mission.
    task = batch.tasks[5]
    _, metrics = simulate(parse_mission(task.mission_yaml))
    row = next(r for r in batch.rows if r["key"] == task.key)
    assert row["min_separation_m"] == metrics["min_separation_m"]
    assert row["formation_error_final_m"] == metrics["formation_error_final_m"]
    # The seed reaches the run (GPS noise): the two seeds of a combination fly differently.
    by_seed = {r["axis:seed"]: r["max_speed_fleet_mps"] for r in batch.rows[:2] + batch.rows[4:6]}
    assert len(set(by_seed.values())) == 2
    # The SITL runs flew over MAVLink: each its own log directory with its vehicles' logs.
    for r in sitl.rows:
        assert list((sitl.out_dir / r["log_dir"]).glob("attempt1/logs/*")), r["log_dir"]
    # Summary per axis value: every value of every axis, with a Wilson interval.
    values = {(e["axis"], e["value"]) for e in batch.summary}
    assert {("n_vehicles", "2"), ("n_vehicles", "3"), ("planner.k_f", "-0.2"), ("seed", "1")} <= values
    everything = next(e for e in batch.summary if e["axis"] == "(all)")
    assert everything["runs"] == 8 and everything["success_rate"] == 1.0
    assert 0.6 < everything["success_lo95"] < 0.7 and everything["success_hi95"] == 1.0  # 8/8


@pytest.mark.integration  # the sweep flies SITL runs over MAVLink
def test_the_same_sweep_on_a_local_ray_cluster_gives_identical_rows(local, tmp_path):
    try:
        ray_batch = sweep(BATCH, tmp_path / "batch", ray="local")
        ray_sitl = sweep(SITL, tmp_path / "sitl", ray="local")
    finally:
        import ray  # imported by the sweep (gcs/sweep/run_ray.py), after its loopback setting

        node_ips = {n["NodeManagerAddress"] for n in ray.nodes()} if ray.is_initialized() else set()
        ray.shutdown()
    assert node_ips == {"127.0.0.1"}  # the test's cluster listens on the loopback only
    batch, sitl = local
    assert comparable(ray_batch.rows) == comparable(batch.rows)
    assert comparable(ray_sitl.rows) == comparable(sitl.rows)


def test_runs_that_raise_or_hang_are_retried_once_then_recorded_failed_and_the_sweep_goes_on(
    tmp_path,
):
    data = {
        **BATCH,
        "name": "failures",
        "seeds": None,
        # 0.05 s records one sample: the report refuses it (ValueError); 5000 s outlives timeout_s
        "axes": {"n_vehicles": [2], "duration_s": [3.0, 0.05, 5000.0]},
        "timeout_s": 5,
    }
    result = sweep(data, tmp_path / "out")
    rows = {r["axis:duration_s"]: r for r in result.rows}
    assert len(rows) == 3
    assert rows[3.0]["status"] == "ok" and rows[3.0]["attempts"] == 1
    hung = rows[5000.0]
    assert hung["status"] == "failed" and hung["error"] == "timed out after 5 s" and hung["attempts"] == 2
    raised = rows[0.05]
    assert raised["status"] == "failed" and raised["attempts"] == 2
    assert raised["error"] == "ValueError: the run recorded fewer than two samples; nothing to evaluate"
    assert not running_workers(result.out_dir), "the hung run's process was left behind"
    assert "timed out after 5 s" in (result.out_dir / "sweep.html").read_text()


@pytest.mark.integration  # the sweep flies SITL runs over MAVLink
def test_resuming_flies_only_the_runs_not_recorded_and_a_changed_mission_flies_again(local, tmp_path):
    batch, _ = local
    out = tmp_path / "batch"
    shutil.copytree(batch.out_dir, out)
    lines = (out / RUNS_FILE).read_text().splitlines()
    (out / RUNS_FILE).write_text("\n".join(lines[:5]) + "\n" + lines[5][:40])  # cut mid-line
    logged: list[str] = []
    result = run_sweep(parse_sweep(yaml.safe_dump(BATCH)), tmp_path, out, workers=2, log=logged.append)
    assert result.skipped == 5
    assert sum(m.startswith("sweep: [") for m in logged) == 3
    assert comparable(result.rows) == comparable(batch.rows)
    # The mission's content is in the key: a different mission is a different run.
    changed = {**BATCH, "set": {**BATCH["set"], "takeoff_alt_m": 6.0}}
    new_keys = {t.key for t in plan_runs(parse_sweep(yaml.safe_dump(changed)), tmp_path)}
    assert not new_keys & {r["key"] for r in batch.rows}


def test_bad_sweep_files_are_refused_with_every_problem_named_before_anything_runs(tmp_path, capsys):
    data = {
        "name": "bad",
        "mission": str(MISSIONS / "liao2014_flight_test.yaml"),
        "set": {"duration_s": 20.0, "events": [{"type": "formation", "t_s": 0, "formation": "triangle"}]},
        "axes": {
            "planner.horizon_steps": [5, 8],  # the potential field has no horizon
            "environment.gps_noise.horizontal_sigma_m": [0.5, -1.0],
            "vehicles.7.controller": ["pid"],
            "vehicles.0.controller": ["pid", "bogus"],
        },
    }
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "axes.planner.horizon_steps: no field 'horizon_steps' in planner" in err
    assert "vehicles has 3 items: no item '7'" in err
    assert "axes.environment.gps_noise.horizontal_sigma_m[1] = -1.0" in err  # the other axes' values too
    assert "4 problem(s); nothing runs" in err
    assert not (tmp_path / "out").exists()
    # Paths right, values wrong: each named by axis, value, field and reason.
    data["axes"] = {k: v for k, v in data["axes"].items() if k.startswith(("environment", "vehicles.0"))}
    path.write_text(yaml.safe_dump(data))
    assert main(["sweep", str(path)]) == 2
    err = capsys.readouterr().err
    assert "axes.environment.gps_noise.horizontal_sigma_m[1] = -1.0: environment.gps_noise." in err
    assert "out of range" in err
    assert 'axes.vehicles.0.controller[1] = "bogus": vehicles.0.controller: unknown onboard controller' in err
    # Values right alone, wrong together: the combination is named.
    data["set"]["events"].append({"type": "formation", "t_s": 2, "formation": "tandem"})
    data["axes"] = {"duration_s": [20.0, 5.0], "events.1.t_s": [2.0, 10.0]}
    with pytest.raises(SweepError) as refused:
        plan_runs(parse_sweep(yaml.safe_dump(data)), tmp_path)
    assert refused.value.problems == [
        "combination {duration_s = 5.0, events.1.t_s = 10.0}: events.1.t_s: after the end of the mission "
        "(duration_s = 5)"
    ]
    # The sweep file's own structure: every problem with its place.
    with pytest.raises(SweepError) as refused:
        parse_sweep(yaml.safe_dump({"name": "x", "axes": {"seed": []}, "timeout_s": -1, "colour": 1}))
    shown = "\n".join(refused.value.problems)
    assert "timeout_s: Input should be greater than 0" in shown and "colour: Extra inputs" in shown


def test_a_ray_address_nobody_answers_at_is_refused_within_seconds_naming_it():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    start = time.monotonic()
    with pytest.raises(RayUnavailable, match=f"no Ray cluster answers at 127.0.0.1:{port}"):
        check_address(f"127.0.0.1:{port}")
    assert time.monotonic() - start < 5.0
    with pytest.raises(RayUnavailable, match="give auto, local, HOST:PORT"):
        check_address("nowhere")
    # Something listens, but it is not a Ray head (it accepts and says nothing).
    with socket.socket() as mute:
        mute.bind(("127.0.0.1", 0))
        mute.listen()
        address = f"127.0.0.1:{mute.getsockname()[1]}"
        start = time.monotonic()
        with pytest.raises(RayUnavailable, match=f"no Ray cluster answers at {address}"):
            check_address(address)
        assert time.monotonic() - start < 8.0


def test_without_ray_installed_ray_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as when it is not installed
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(BATCH))
    assert main(["sweep", str(path), "--ray", "auto", "--out", str(tmp_path / "out")]) == 2
    assert "Ray is not installed: pip install '.[cluster]'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_ready_sweeps_in_sweeps_plan_every_run(tmp_path):
    root = Path(__file__).resolve().parents[1] / "sweeps"
    counts = {}
    for path in sorted(root.glob("*.yaml")):
        spec = parse_sweep(path.read_text(), str(path))
        counts[path.stem] = len(plan_runs(spec, root))
    assert counts == {
        "liao2014_flight_test_seeds": 50,
        "mmpc_case4_seeds": 20,
        "potential_field_fleet_size": 15,
    }
