"""The sweep file: what to vary, how to fly each run, what to collect.

    name: liao_seeds
    mission: ../mission_files/liao2014_flight_test.yaml   # relative to the sweep file
    # or  generated: {kind: grid, duration_s: 60}          # gcs/mission/generated.py, with n_vehicles
    simulator: batch                # batch: in-process (gcs/sim/batch.py); sitl: SITL over MAVLink
    set: {duration_s: 120}          # fixed changes to the base mission, by field path
    seeds: {start: 0, count: 50}    # or a list; sets the mission's `seed`
    axes:                           # field path -> values; every combination is flown
      environment.gps_noise.horizontal_sigma_m: [0.5, 1.0, 2.0]
    metrics: [min_separation_m, slot_error_rms_m]   # summarised and plotted (every metric is recorded)
    timeout_s: 600                  # a run taking longer is killed (then retried once)

Structural problems are reported here (SweepError, every one with its path in the sweep file);
whether the paths and values fit the mission is checked by gcs/sweep/expand.py.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from vehicles.yaml_files import MAX_YAML_BYTES, UniqueKeyLoader, read_text_bounded

N_VEHICLES = "n_vehicles"  # the axis of a generated mission's fleet size
MAX_RUNS = 100_000


class SweepError(Exception):
    """An invalid sweep; `problems` holds one "<where>: <what>" per problem."""

    def __init__(self, problems: list[str], source: str = ""):
        self.problems = list(problems)
        self.source = source
        super().__init__(
            f"{len(self.problems)} problem(s) in {source or 'the sweep'}:\n" + "\n".join(problems)
        )


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Generated(_Strict):
    kind: Literal["grid"] = Field(description="gcs/mission/generated.py grid_mission: a grid behind a leader")
    duration_s: float = Field(90.0, gt=0)


class SeedRange(_Strict):
    start: int = Field(0, ge=0)
    count: int = Field(ge=1, le=MAX_RUNS)


class SweepSpec(_Strict):
    name: str = Field(min_length=1)
    description: str = ""
    mission: str | None = None
    generated: Generated | None = None
    simulator: Literal["batch", "sitl"] = "batch"
    set: dict[str, Any] = {}
    seeds: SeedRange | list[int] | None = None
    axes: dict[str, list[Any]] = {}
    metrics: list[str] = ["min_separation_m", "slot_error_rms_m", "slot_error_max_m"]
    timeout_s: float = Field(600.0, gt=0)
    retries: int = Field(1, ge=0, le=5)

    @model_validator(mode="after")
    def _one_base(self) -> SweepSpec:
        if (self.mission is None) == (self.generated is None):
            raise ValueError("give exactly one of `mission` (a mission file) and `generated`")
        for path, values in self.axes.items():
            if not values:
                raise ValueError(f"axes.{path}: give at least one value")
        if N_VEHICLES in self.axes and self.generated is None:
            raise ValueError(f"axes.{N_VEHICLES}: the fleet size is an axis of a `generated` mission only")
        return self

    def seed_list(self) -> list[int] | None:
        if self.seeds is None:
            return None
        if isinstance(self.seeds, SeedRange):
            return list(range(self.seeds.start, self.seeds.start + self.seeds.count))
        return list(self.seeds)


def load_sweep(path: str | os.PathLike) -> tuple[SweepSpec, Path]:
    """The sweep file's spec and the directory its relative paths start from; SweepError else."""
    path = Path(path)
    try:
        text = read_text_bounded(path, MAX_YAML_BYTES, regular_only=False)
    except FileNotFoundError:
        raise SweepError([f"(file): no such file: {path}"], str(path)) from None
    except (OSError, ValueError) as exc:
        raise SweepError([f"(file): cannot read {path}: {exc}"], str(path)) from None
    return parse_sweep(text, str(path)), path.parent


def parse_sweep(text: str, source: str = "") -> SweepSpec:
    import yaml

    loader = UniqueKeyLoader(text)
    try:
        data = loader.get_single_data()
    except yaml.YAMLError as exc:
        raise SweepError([f"(file): YAML error: {exc}"], source) from None
    finally:
        loader.dispose()
    if not isinstance(data, dict):
        raise SweepError(["(top level): a sweep is a mapping of fields (name: ..., axes: ...)"], source)
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            where = ".".join(str(p) for p in err["loc"]) or "(top level)"
            problems.append(f"{where}: {err['msg']}")
        raise SweepError(problems, source) from None
