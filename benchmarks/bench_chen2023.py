"""Chen & Deng 2023 claims 5-8: the formation laws of leader_follower_smc side by side.

Run: .venv/bin/python benchmarks/bench_chen2023.py [--quick]

Flies mission_files/chen2023_helix.yaml in the batch simulator (gcs/sim/batch.py) with each law
of the planner (gcs/sim/law_comparison.py: one run per row), in three airs: calm (the mission
file), the wind mission's steady 1.8 m/s wind with periodic 2.1 m/s gusts
(chen2023_helix_wind.yaml: the paper's "under interference"), and the steady wind alone. Laws:
the proposed sliding mode with the 3-branch PIDNN (pid3) and with the 5-node tanh network, the
proposed law with its network frozen (adapt_gain false), the PID, and plain sign SMC at its
default gain and at two others (its chattering scales with its gain). Per row: the time the
follower enters the 0.2 m band for good, the steady-state (after 10 s) RMS and largest slot
error, the chattering (total variation per second of the command's feedback part u - a_ref, in
m/s^3), the total variation of the whole command, the mean switching gain, the wall time.
Then the claims as the tests assert them (tests/test_leader_follower_smc.py), from these runs.
--quick: the wind mission only, the three laws of the paper.
Summary line: `proposed_rms_m X pid_rms_m Y proposed_chattering Z sign_chattering W` (wind).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

from gcs.mission.loader import load_mission
from gcs.mission.schema import Mission
from gcs.sim.law_comparison import LawFigures, fly_law, with_changes

ROOT = Path(__file__).resolve().parent.parent
CALM = ROOT / "mission_files" / "chen2023_helix.yaml"
WIND = ROOT / "mission_files" / "chen2023_helix_wind.yaml"

ROWS: list[tuple[str, dict]] = [
    ("proposed (pid3)", {"law": "proposed"}),
    ("proposed (tanh5)", {"law": "proposed", "gain_network": "tanh5"}),
    ("proposed, network frozen", {"law": "proposed", "adapt_gain": False}),
    ("pid", {"law": "pid"}),
    ("sign_smc (0.5 m/s^2)", {"law": "sign_smc"}),
    ("sign_smc (0.3 m/s^2)", {"law": "sign_smc", "sign_gain_mps2": 0.3}),
    ("sign_smc (1.0 m/s^2)", {"law": "sign_smc", "sign_gain_mps2": 1.0}),
]
QUICK_ROWS = [ROWS[0], ROWS[3], ROWS[4]]


def airs() -> list[tuple[str, Mission]]:
    wind = load_mission(WIND)
    steady = with_changes(wind, environment={"wind_ned_mps": wind.environment.wind_ned_mps})
    return [("calm", load_mission(CALM)), ("wind + gusts", wind), ("steady wind", steady)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the wind mission, three laws")
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, nproc {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; "
        "batch simulator, 30 s formation, steady state from 10 s"
    )
    header = (
        f"{'air':13s} {'law':26s} {'settle_s':>8s} {'rms_m':>7s} {'max_m':>7s} "
        f"{'chatter':>8s} {'cmd_tv':>7s} {'gain':>6s} {'wall_s':>6s}"
    )
    print(header)
    print("-" * len(header))
    results: dict[tuple[str, str], LawFigures] = {}
    chosen = [a for a in airs() if a[0] == "wind + gusts"] if args.quick else airs()
    for air, mission in chosen:
        for name, planner in QUICK_ROWS if args.quick else ROWS:
            t0 = time.perf_counter()
            f, _ = fly_law(mission, **planner)
            wall = time.perf_counter() - t0
            results[(air, name)] = f
            print(
                f"{air:13s} {name:26s} {f.settle_s:8.2f} {f.rms_m:7.3f} {f.max_m:7.3f} "
                f"{f.chattering_mps3:8.2f} {f.command_tv_mps3:7.2f} {f.mean_gain_mps2:6.2f} {wall:6.2f}"
            )
    wind_prop = results[("wind + gusts", "proposed (pid3)")]
    wind_pid = results[("wind + gusts", "pid")]
    wind_sign = results[("wind + gusts", "sign_smc (0.5 m/s^2)")]
    print()
    print("claims (wind + gusts, as tests/test_leader_follower_smc.py asserts them):")
    print(
        f"  5: chattering proposed {wind_prop.chattering_mps3:.2f} < 0.2 x sign_smc "
        f"{wind_sign.chattering_mps3:.2f} m/s^3: "
        f"{wind_prop.chattering_mps3 < 0.2 * wind_sign.chattering_mps3}"
    )
    print(
        f"  6: rms proposed {wind_prop.rms_m:.3f} <= pid {wind_pid.rms_m:.3f} m: "
        f"{wind_prop.rms_m <= wind_pid.rms_m}"
    )
    print(
        f"  7: proposed in the 0.2 m band from {wind_prop.settle_s:.2f} s, largest error after 10 s "
        f"{wind_prop.max_m:.3f} m"
    )
    print(
        f"proposed_rms_m {wind_prop.rms_m:.3f} pid_rms_m {wind_pid.rms_m:.3f} "
        f"proposed_chattering {wind_prop.chattering_mps3:.2f} sign_chattering {wind_sign.chattering_mps3:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
