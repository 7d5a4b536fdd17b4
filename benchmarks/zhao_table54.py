"""Zhao 2012 Tables 5.3 and 5.4 in one run: the input-hold, variable-horizon MPC (hold_mpc) for
N = 5, 6, 7 against the conventional MPC (no hold, fixed 50-step horizon of Td = 0.04 s).

    .venv/bin/python benchmarks/zhao_table54.py [--quick] [--runs K] [--seed S]

Scenario (the thesis states none of it, spec §6.2; all project choices):
- the follower: the full quadrotor physics (vehicles/simulated_quad.py, Hummingbird) flown by
  the `rfl` bottom layer at its own rates, fed the MPC's x_m (position + velocity) at 50 Hz;
  no wind (the comparison is of the two MPCs, not of the gust rejection);
- the leader: a virtual wand at 1 m altitude moving at 0.2 m/s in a random horizontal direction
  (constant velocity, which is also the MPC's leader prediction); slot [0, 0.7, -0.9] m;
- initial conditions (seeded, the same for every MPC): the follower hovers at rest at
  slot + offset, the offset uniform in direction with horizontal distance uniform in [1, 4] m and
  a vertical offset uniform in [-0.8, 0.8] m;
- each run lasts 12 s (60 MPC updates at 5 Hz; the conventional MPC re-plans at the same 5 Hz).
What is timed, the same for both MPCs: the WHOLE MPC update, i.e. the wall time (perf_counter, ms,
this 2-core machine, shared) of the HoldMpcPlanner.step call that re-plans: the horizon choice with
all its QPs (OSQP, warm-started), the reference and obstacle rows, the plan, the command. The QP
set-up (one per horizon) is done before the flight (HoldMpcPlanner.prepare) and is not timed:
a flight builds it once, and the benchmark builds (and prepares) a new planner per run. Also printed: the CPU
time of the same call (time.thread_time: what the update costs without the other processes on
the shared machine preempting it, which inflates the wall-time tail), the sum of the QP solve
calls alone (PlannerStepInfo.solve_ms), the QP size of each MPC, and for N = 5 a
breakdown of the update time by search phase ("start": the first update's scan; "shift":
Theorem 2's H_prev - 1; "near": {H_prev - 1, H_prev, H_prev + 1} at H_prev <= 2; "rescan": the scan
after no candidate was feasible; "fixed": the conventional MPC's one QP), with how many of the
updates above the 95th percentile each phase accounts for. For the proposed MPC also the chosen
horizon H (blocks). "Formation error" (the thesis does not define it): per run the RMS of
|p - (leader + slot)| over its last 4 s (after acquisition), then the mean over runs. The last
line is
    mean_ratio X max_ratio Y error_proposed_m A error_conventional_m B
    ... mean_ratio_miqp X2 max_ratio_miqp Y2
with X, Y = conventional / proposed (N = 5) mean and max whole-update times (thesis: 13.5, 17.4)
and A, B the formation errors (thesis: 0.13, 0.06 m); X2, Y2 the same ratios with an obstacle on
the way solved with the thesis's face binaries (obstacle_method: miqp, --miqp-runs runs,
--miqp-nodes nodes). `--h-study` prints only the mean-H study of the README (what is averaged,
where the follower starts). Printed as measured, nothing tuned to match.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs.planners.base import FormationReference, PlannerContext, VehicleObservation  # noqa: E402
from gcs.planners.hold_mpc.config import HoldMpcConfig  # noqa: E402
from gcs.planners.hold_mpc.core import HoldMpc  # noqa: E402
from gcs.planners.hold_mpc.planner import HoldMpcPlanner  # noqa: E402
from vehicles.control.closed_loop import hover_state  # noqa: E402
from vehicles.control.registry import make_controller  # noqa: E402
from vehicles.control.setpoint import Setpoint  # noqa: E402
from vehicles.environment import GpsSpec  # noqa: E402
from vehicles.quadcopter import QuadParams  # noqa: E402
from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad  # noqa: E402

SLOT = np.array([0.0, 0.7, -0.9])
LEADER_START = np.array([0.0, 0.0, -1.0])
LEADER_SPEED_MPS = 0.2
RUN_S = 12.0
ERROR_WINDOW_S = 4.0


def initial_conditions(runs: int, seed: int, dist_m: tuple[float, float] = (1.0, 4.0)):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(runs):
        bearing = rng.uniform(0.0, 2.0 * math.pi)
        dist = rng.uniform(*dist_m)
        dz = rng.uniform(-0.8, 0.8)
        heading = rng.uniform(0.0, 2.0 * math.pi)
        offset = np.array([dist * math.cos(bearing), dist * math.sin(bearing), dz])
        lv = LEADER_SPEED_MPS * np.array([math.cos(heading), math.sin(heading), 0.0])
        out.append((offset, lv))
    return out


def fly(config: HoldMpcConfig, offset, leader_vel, obstacles=()) -> dict:
    params = QuadParams()
    start = LEADER_START + SLOT + offset
    sim = SimulatedQuad(params, hover_state(tuple(start), params), gps=GpsSpec(fix_delay_s=0.0))
    ctrl = make_controller("rfl", params)
    ctrl.reset(0.0)
    planner = HoldMpcPlanner(PlannerContext.for_vehicles(["f"]), config)  # the Hummingbird
    planner.prepare()
    per = int(round(PHYSICS_RATE_HZ / planner.rate_hz))
    dt = 1.0 / PHYSICS_RATE_HZ
    update_ms, cpu_ms, qp_ms, phases, horizons, err_sq = [], [], [], [], [], []
    fallbacks = 0
    counters: dict[str, int] = {}
    sp = None
    for k in range(int(RUN_S * PHYSICS_RATE_HZ)):
        t = k * dt
        if k % per == 0:
            s = sim.state
            leader = LEADER_START + leader_vel * t
            ref = FormationReference(
                leader, 0.0, {"f": SLOT}, np.zeros(3), leader_velocity_ned_mps=leader_vel, obstacles=obstacles
            )
            obs = {"f": VehicleObservation(np.array(s.position_ned_m), np.array(s.velocity_ned_mps), 0.0)}
            t0, c0 = time.perf_counter(), time.thread_time()
            cmd = planner.step(t, obs, ref)["f"]
            wall_ms = (time.perf_counter() - t0) * 1e3
            thread_ms = (time.thread_time() - c0) * 1e3
            info = planner.last_info
            if info.extra["updated"]:
                update_ms.append(wall_ms)
                cpu_ms.append(thread_ms)
                qp_ms.append(info.solve_ms)
                log = info.extra["search"].get("f", [])
                phases.append("+".join(dict.fromkeys(entry[0] for entry in log)) or "none")
                horizons.append(info.extra["horizon_blocks"]["f"])
            fallbacks += len(info.fallbacks)
            for name, count in info.extra.get("_counters", {}).items():
                counters[name] = counters.get(name, 0) + count
            acc = cmd.acceleration_ned_mps2
            sp = Setpoint(
                tuple(cmd.position_ned_m),
                tuple(cmd.velocity_ned_mps),
                tuple(acc) if acc is not None else (math.nan,) * 3,
                yaw_rad=0.0,
            )
            if t >= RUN_S - ERROR_WINDOW_S:
                err_sq.append(float(np.sum((np.array(s.position_ned_m) - leader - SLOT) ** 2)))
        sim.fly(ctrl, sp, dt)
    return {
        "update_ms": update_ms,
        "qp_ms": qp_ms,
        "cpu_ms": cpu_ms,
        "phases": phases,
        "horizons": horizons,
        "error_m": math.sqrt(sum(err_sq) / len(err_sq)),
        "fallbacks": fallbacks,
        "counters": counters,
    }


def obstacle_between(offset) -> tuple:
    """Project choice (the thesis gives no obstacle of these runs): a 0.4 m box, 0.3 m margin,
    half-way between the follower's start and its slot, across the straight way."""
    from gcs.obstacles import Prism
    from gcs.planners.base import ActiveObstacle

    mid = (LEADER_START + SLOT + 0.5 * offset)[:2]
    sq = np.array([[-0.2, -0.2], [0.2, -0.2], [0.2, 0.2], [-0.2, 0.2]]) + mid
    return (ActiveObstacle("box", Prism(sq, 0.0, 5.0), False, 0.3),)


def mean_h_until_acquired(horizons) -> float:
    """Mean H over the updates until the first H = 1 (the target set reached)."""
    cut = horizons.index(1) + 1 if 1 in horizons else len(horizons)
    return statistics.fmean(horizons[:cut])


def h_study(runs: int, seed: int) -> None:
    """The mean-H gap, measured: mean H over the whole 12 s run and until acquisition, for the
    benchmark's initial distances (1-4 m) and farther ones (4-8 m)."""
    print("Mean H (blocks) by what is averaged and where the follower starts")
    print(f"{'N':>3} {'start m':>8} {'whole run':>10} {'to acquisition':>15} {'H max':>6}")
    for dist in ((1.0, 4.0), (4.0, 8.0)):
        ics = initial_conditions(runs, seed, dist)
        for n in (5, 6, 7):
            rs = [fly(HoldMpcConfig(type="hold_mpc", hold_steps=n), off, lv) for off, lv in ics]
            whole = statistics.fmean(h for r in rs for h in r["horizons"])
            acq = statistics.fmean(mean_h_until_acquired(r["horizons"]) for r in rs)
            hmax = max(max(r["horizons"]) for r in rs)
            print(f"{n:>3} {dist[0]:>3.0f}-{dist[1]:<4.0f} {whole:10.1f} {acq:15.1f} {hmax:6d}", flush=True)


def stats(values) -> tuple[float, float, float, float]:
    return max(values), min(values), statistics.fmean(values), statistics.pstdev(values)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="5 initial conditions instead of 50")
    ap.add_argument("--runs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=54)
    ap.add_argument(
        "--uplink",
        choices=("pos_vel_acc", "pos_vel"),
        default="pos_vel_acc",
        help="what the MPC streams: x_m plus the plan's acceleration (default, the a_r of (5.37)) or "
        "position + velocity only (the thesis's Xbee uplink)",
    )
    ap.add_argument("--miqp-runs", type=int, default=2, help="runs of the obstacle rows (MIQP is slow)")
    ap.add_argument("--miqp-nodes", type=int, default=50, help="miqp_max_nodes of the obstacle rows")
    ap.add_argument("--h-study", action="store_true", help="only the mean-H study (README)")
    args = ap.parse_args(argv)
    runs = args.runs or (5 if args.quick else 50)
    if args.h_study:
        h_study(runs, args.seed)
        return 0
    ics = initial_conditions(runs, args.seed)
    uplink = {"acceleration_feedforward": args.uplink == "pos_vel_acc"}
    configs = [(f"proposed N={n}", HoldMpcConfig(type="hold_mpc", hold_steps=n, **uplink)) for n in (5, 6, 7)]
    configs.append(
        ("conventional", HoldMpcConfig(type="hold_mpc", hold_steps=5, fixed_horizon_steps=50, **uplink))
    )
    results = {}
    print(f"# {runs} initial conditions (seed {args.seed}), uplink {args.uplink}", flush=True)
    for name, config in configs:
        t0 = time.perf_counter()
        rs = [fly(config, off, lv) for off, lv in ics]
        results[name] = rs
        print(f"# {name}: {runs} runs in {time.perf_counter() - t0:.1f} s wall", flush=True)

    print()
    print("Table 5.3: time per MPC update (ms, whole update incl. the horizon choice) and horizon H (blocks)")
    print(f"{'N':>3} {'max':>8} {'min':>8} {'mean':>8} {'std':>8} {'median':>8} {'p95':>8} | "
          f"{'H max':>5} {'H min':>5} {'H mean':>6} {'H std':>5} | fallbacks")  # fmt: skip
    for n in (5, 6, 7):
        rs = results[f"proposed N={n}"]
        ms = [m for r in rs for m in r["update_ms"]]
        hs = [h for r in rs for h in r["horizons"]]
        mx, mn, mean, sd = stats(ms)
        hmx, hmn, hmean, hsd = stats(hs)
        med, p95 = np.median(ms), np.percentile(ms, 95)
        print(
            f"{n:>3} {mx:8.2f} {mn:8.3f} {mean:8.2f} {sd:8.2f} {med:8.2f} {p95:8.2f} | "
            f"{hmx:5d} {hmn:5d} {hmean:6.1f} {hsd:5.1f} | {sum(r['fallbacks'] for r in rs)}"
        )
    print()
    print("Per MPC update (ms): whole update (wall), its CPU time (this thread), the QP solve calls alone")
    print(
        f"{'':>16} {'median':>8} {'p95':>8} {'max':>8} | {'CPU med':>8} {'CPU p95':>8} {'CPU max':>8} | "
        f"{'QP med':>8} {'QP p95':>8} {'QP max':>8}"
    )
    for key in (*(f"proposed N={n}" for n in (5, 6, 7)), "conventional"):
        cols = []
        for field in ("update_ms", "cpu_ms", "qp_ms"):
            v = [m for r in results[key] for m in r[field]]
            cols.append(f"{np.median(v):8.2f} {np.percentile(v, 95):8.2f} {max(v):8.2f}")
        print(f"{key:>16} " + " | ".join(cols))
    print()
    for key, config in configs:
        if key in ("proposed N=5", "conventional"):
            core = HoldMpc(config, QuadParams())
            h = config.max_steps if config.conventional else 10
            qp = core.problem(h, 0)
            print(
                f"QP size, {key} at {qp.t_steps} fine steps ({h} blocks): {qp.nvar} variables, "
                f"{qp.m} rows, {qp.amat.nnz} nonzeros in A, {qp.pmat.nnz} in P"
            )
    print()
    rs = results["proposed N=5"]
    ms = np.array([m for r in rs for m in r["update_ms"]])
    ph = [p for r in rs for p in r["phases"]]
    p95 = np.percentile(ms, 95)
    print(f"N = 5 update time by search phase (p95 = {p95:.2f} ms)")
    print(f"{'phase':>14} {'updates':>7} {'total ms':>9} {'mean ms':>8} {'max ms':>8} {'> p95':>6}")
    for name in sorted(set(ph), key=lambda n: -sum(m for m, p in zip(ms, ph, strict=True) if p == n)):
        sel = np.array([p == name for p in ph])
        print(
            f"{name:>14} {int(sel.sum()):7d} {ms[sel].sum():9.1f} {ms[sel].mean():8.2f} "
            f"{ms[sel].max():8.2f} {int(np.sum(ms[sel] > p95)):6d}"
        )
    print()
    print("Table 5.4: proposed (N = 5, variable H) vs conventional (N = 1, fixed 50 steps), whole update")
    print(f"{'':>13} {'max ms':>8} {'min ms':>8} {'mean ms':>8} {'std ms':>8} {'error m':>8}")
    row = {}
    for label, key in (("proposed", "proposed N=5"), ("conventional", "conventional")):
        rs = results[key]
        ms = [m for r in rs for m in r["update_ms"]]
        err = statistics.fmean(r["error_m"] for r in rs)
        row[label] = (*stats(ms), err)
        mx, mn, mean, sd, e = row[label]
        print(f"{label:>13} {mx:8.2f} {mn:8.3f} {mean:8.2f} {sd:8.2f} {e:8.3f}")
    print()
    mean_ratio = row["conventional"][2] / row["proposed"][2]
    max_ratio = row["conventional"][0] / row["proposed"][0]
    miqp = obstacle_rows(ics[: args.miqp_runs], args.miqp_nodes, uplink)
    print(
        f"mean_ratio {mean_ratio:.1f} max_ratio {max_ratio:.1f} "
        f"error_proposed_m {row['proposed'][4]:.3f} error_conventional_m {row['conventional'][4]:.3f} "
        f"mean_ratio_miqp {miqp[0]:.1f} max_ratio_miqp {miqp[1]:.1f}"
    )
    return 0


def obstacle_rows(ics, max_nodes: int, uplink: dict) -> tuple[float, float]:
    """Table 5.4 with an obstacle on the way (obstacle_between), both MPCs, convexified and MIQP
    (the thesis's binaries); returns the MIQP conventional / proposed mean and max ratios."""
    print()
    print(f"Table 5.4 with an obstacle ({len(ics)} runs, miqp_max_nodes {max_nodes}), whole update")
    print(f"{'':>26} {'max ms':>9} {'min ms':>8} {'mean ms':>9} {'std ms':>8} {'error m':>8} | counters")
    out = {}
    for label, extra in (("proposed", {}), ("conventional", {"fixed_horizon_steps": 50})):
        for method in ("convexified", "miqp"):
            cfg = HoldMpcConfig(
                type="hold_mpc",
                hold_steps=5,
                obstacle_method=method,
                miqp_max_nodes=max_nodes,
                **extra,
                **uplink,
            )
            rs = [fly(cfg, off, lv, obstacle_between(off)) for off, lv in ics]
            ms = [m for r in rs for m in r["update_ms"]]
            counters: dict[str, int] = {}
            for r in rs:
                for k, v in r["counters"].items():
                    counters[k] = counters.get(k, 0) + v
            mx, mn, mean, sd = stats(ms)
            err = statistics.fmean(r["error_m"] for r in rs)
            out[(label, method)] = (mx, mean)
            name = f"{label} {method}"
            print(f"{name:>26} {mx:9.2f} {mn:8.3f} {mean:9.2f} {sd:8.2f} {err:8.3f} | {counters}", flush=True)
    conv, prop = out[("conventional", "miqp")], out[("proposed", "miqp")]
    return conv[1] / prop[1], conv[0] / prop[0]


if __name__ == "__main__":
    raise SystemExit(main())
