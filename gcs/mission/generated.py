"""Missions generated for a number of vehicles: fleets of any size for scale benchmarks,
determinism tests and sweeps over the fleet size.

`grid_mission(n)`: n PX4 pid quads spawned on a grid one spacing behind their slots, flying a
grid formation behind a virtual leader that waits a third of the run, then moves off north at
2 m/s, under the Liao 2014 potential field (docs/methods/liao2014_potential_field.md) with its
paper gains over the 4-neighbour grid graph. The spacing (6 m) is above the potential's
avoidance radius R_a = 5 m, so the formation's own repulsion does not fight its slots.
The result is a plain dict, the mission file's YAML form (`yaml.safe_dump` writes it).
"""

from __future__ import annotations

import math

SPACING_M = 6.0
ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}  # PX4 SITL's default home


def grid_shape(n: int) -> tuple[int, int]:
    """(rows, columns) of the smallest near-square grid holding n vehicles."""
    cols = max(1, math.ceil(math.sqrt(n)))
    return math.ceil(n / cols), cols


def grid_edges(ids: list[str], cols: int) -> list[list[str]]:
    """The 4-neighbour grid graph: each vehicle to the next in its row and in its column."""
    edges = []
    for k, vid in enumerate(ids):
        if (k + 1) % cols and k + 1 < len(ids):
            edges.append([vid, ids[k + 1]])
        if k + cols < len(ids):
            edges.append([vid, ids[k + cols]])
    return edges


def grid_mission(n: int, duration_s: float = 90.0, seed: int = 0, name: str | None = None) -> dict:
    if not 1 <= n <= 250:
        raise ValueError(f"a generated fleet has 1..250 vehicles (MAVLink sysids), got {n}")
    rows, cols = grid_shape(n)
    ids = [f"uav{k + 1}" for k in range(n)]

    def cell(k: int) -> tuple[float, float]:
        r, c = divmod(k, cols)
        return -SPACING_M * r, SPACING_M * (c - (cols - 1) / 2.0)

    vehicles = []
    slots = {}
    for k, vid in enumerate(ids):
        north, east = cell(k)
        vehicles.append(
            {
                "id": vid,
                "type": "quad",
                "dialect": "px4",
                "controller": "pid",
                # Spawned one spacing behind its slot: the fleet moves into shape, no paths cross.
                "spawn_ned_m": [round(north - SPACING_M, 3), round(east, 3), 0.0],
                "spawn_yaw_rad": 0.0,
                "limits": {"max_speed_mps": 5.0, "max_tilt_rad": 0.3},
            }
        )
        slots[vid] = [round(north, 3), round(east, 3), 0.0]
    leg_m = 2.0 * duration_s / 3.0  # the leader walks at 2 m/s for two thirds of the run
    return {
        "name": name or f"grid{n}",
        "description": f"{n} quads in a {rows} x {cols} grid behind a virtual leader (generated)",
        "seed": seed,
        "origin": dict(ORIGIN),
        "duration_s": float(duration_s),
        "takeoff_alt_m": 5.0,
        "vehicles": vehicles,
        "formations": {"grid": {"slots_m": slots}},
        "leader": {
            "type": "virtual",
            "motion": "linear",
            "waypoints": [
                {"t_s": 0.0, "ned_m": [0.0, 0.0, -5.0]},
                {"t_s": duration_s / 3.0, "ned_m": [0.0, 0.0, -5.0]},
                {"t_s": duration_s, "ned_m": [leg_m, 0.0, -5.0]},
            ],
        },
        # Each vehicle couples to its grid neighbours, as a large fleet would (the complete graph of
        # the paper's three vehicles would sum a hundred pair forces on each of a hundred).
        "planner": {"type": "potential_field", "rate_hz": 10, "graph": {"edges": grid_edges(ids, cols)}},
        "events": [{"type": "formation", "t_s": 0.0, "formation": "grid"}],
        "criteria": {"min_separation_m": 3.0, "steady_state_settle_s": 20.0, "shape_reached_rms_m": 1.0},
    }
