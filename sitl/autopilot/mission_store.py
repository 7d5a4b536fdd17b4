"""The vehicle's accepted mission, fence and rally lists.

Pure state, no protocol: `MissionServer` fills it once an upload has completed and validated
(`replace` swaps the whole list at once, so a failed upload loses nothing, as PX4's alternating
dataman slots do); the autopilot reads it and watches `version(mission_type)` to rebuild the
fence or restart the mission when a list changes.

ArduPilot keeps home as mission item 0 (AP_Mission::read_cmd_from_storage): the uploaded item 0
is stored but reads back as the current home (`set_home` or the `home_item` callable), and
missions start at seq 1. PX4 stores item 0 like any other and starts at 0.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from sitl.autopilot.mission_items import (
    DEFAULT_CAPACITY,
    DIALECTS,
    MISSION,
    MISSION_TYPES,
    MissionItem,
    home_item,
)
from vehicles.frames import GeoPoint


class MissionStore:
    def __init__(
        self,
        dialect: str = "px4",
        capacity: int = DEFAULT_CAPACITY,
        home_item: Callable[[], MissionItem | None] | None = None,
    ) -> None:
        if dialect not in DIALECTS:
            raise ValueError(f"unknown dialect {dialect!r}; expected one of {', '.join(DIALECTS)}")
        self.dialect = dialect
        self.capacity = capacity
        self._home_item_fn = home_item
        self._home: GeoPoint | None = None
        self._lists: dict[int, tuple[MissionItem, ...]] = {t: () for t in MISSION_TYPES}
        self._versions: dict[int, int] = {t: 0 for t in MISSION_TYPES}
        self.current_seq = 0  # the mission item AUTO flies next (type 0)

    # ------------------------------------------------------------------ home (ArduPilot)
    @property
    def home_at_seq0(self) -> bool:
        return self.dialect == "ardupilot"

    @property
    def first_seq(self) -> int:
        """The first item a mission flies: 1 on ArduPilot (0 is home), 0 on PX4."""
        return 1 if self.home_at_seq0 else 0

    def set_home(self, home: GeoPoint | None) -> None:
        self._home = home

    def home_item(self) -> MissionItem | None:
        if self._home_item_fn is not None:
            item = self._home_item_fn()
            if item is not None:
                return item
        return home_item(self._home) if self._home is not None else None

    # ------------------------------------------------------------------ reading
    def _check_type(self, mission_type: int) -> None:
        if mission_type not in MISSION_TYPES:
            raise ValueError(f"mission_type {mission_type} is not one of {MISSION_TYPES}")

    def items(self, mission_type: int = MISSION) -> tuple[MissionItem, ...]:
        """The accepted list; on ArduPilot item 0 of a mission is the current home."""
        self._check_type(mission_type)
        items = self._lists[mission_type]
        if mission_type == MISSION and self.home_at_seq0 and items:
            home = self.home_item()
            if home is not None:
                return (home,) + items[1:]
        return items

    def item(self, mission_type: int, seq: int) -> MissionItem | None:
        """One item for a download; ArduPilot always lets home (seq 0) be read."""
        items = self.items(mission_type)
        if 0 <= seq < len(items):
            return items[seq]
        if mission_type == MISSION and seq == 0 and self.home_at_seq0:
            return self.home_item()
        return None

    def count(self, mission_type: int = MISSION) -> int:
        self._check_type(mission_type)
        return len(self._lists[mission_type])

    def version(self, mission_type: int = MISSION) -> int:
        """Counts every replace/clear of that list (the autopilot's cue to rebuild)."""
        self._check_type(mission_type)
        return self._versions[mission_type]

    @property
    def flyable_count(self) -> int:
        """Mission items that can be flown (ArduPilot's home item excluded)."""
        return max(0, self.count(MISSION) - self.first_seq)

    # ------------------------------------------------------------------ writing
    def replace(self, mission_type: int, items: Iterable[MissionItem]) -> None:
        """Swap in a whole validated list. The items' seq must be 0..n-1 in order."""
        self._check_type(mission_type)
        new = tuple(items)
        for i, item in enumerate(new):
            if item.seq != i:
                raise ValueError(f"item {i} has seq {item.seq}; a list must be numbered 0..{len(new) - 1}")
            if item.mission_type != mission_type:
                raise ValueError(f"item {i} has mission_type {item.mission_type}, not {mission_type}")
        if len(new) > self.capacity:
            raise ValueError(f"{len(new)} items exceed the capacity of {self.capacity}")
        if mission_type == MISSION and self.home_at_seq0 and new:
            home = self.home_item()
            if home is not None:
                new = (home,) + new[1:]
        self._lists[mission_type] = new
        self._versions[mission_type] += 1
        if mission_type == MISSION:
            self.current_seq = self._initial_current(new)

    def _initial_current(self, items: tuple[MissionItem, ...]) -> int:
        if self.home_at_seq0:
            return 1 if len(items) > 1 else 0  # ArduPilot ignores the uploaded current flags
        # PX4: the item uploaded with current=1 (MavlinkMissionManager), else the first.
        return next((i.seq for i in items if i.current == 1), 0)

    def clear(self, mission_type: int = MISSION) -> None:
        self._check_type(mission_type)
        self._lists[mission_type] = ()
        self._versions[mission_type] += 1
        if mission_type == MISSION:
            self.current_seq = 0

    def set_current(self, seq: int) -> bool:
        """Make `seq` the item AUTO flies next. False (nothing changes) if it is not in the list.

        On ArduPilot seq 0 is home, which is never flown: it selects the first item, 1.
        """
        n = self.count(MISSION)
        if not 0 <= seq < n:
            return False
        if self.home_at_seq0 and seq == 0:
            if n < 2:
                return False
            seq = 1
        self.current_seq = seq
        return True
