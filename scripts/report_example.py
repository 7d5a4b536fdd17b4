"""The README's example of the run's pictures: fly a mission in the batch simulator (in-process,
no sockets) and write its report.html and the top-view figure as a PNG, with the same code that
`gcs run` uses (gcs/report_html.py, gcs/report_figures.py).

    .venv/bin/python scripts/report_example.py [MISSION] [--out DIR] [--html FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gcs.mission.loader import load_mission
from gcs.report import criteria_held
from gcs.report_figures import top_view
from gcs.report_html import write_report_html
from gcs.sim.batch import simulate

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", nargs="?", default=str(ROOT / "mission_files" / "zhao_ch4_case2.yaml"))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images", help="where the PNG goes")
    ap.add_argument("--html", type=Path, default=ROOT / "runs" / "example_report.html")
    args = ap.parse_args()
    mission = load_mission(args.mission)
    trace, metrics = simulate(mission)
    report = {"mission": mission.name, "ok": criteria_held(metrics), "error": None, "metrics": metrics}
    args.out.mkdir(parents=True, exist_ok=True)
    args.html.parent.mkdir(parents=True, exist_ok=True)
    write_report_html(args.html, report, trace, mission)
    top_view(trace, mission).savefig(args.out / "report_top_view.png")
    print(f"wrote {args.out / 'report_top_view.png'} and {args.html}")


if __name__ == "__main__":
    main()
