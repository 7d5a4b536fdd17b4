"""Per-vehicle degradation: one vehicle's fault takes that vehicle out of the formation, not the
fleet out of the sky.

A vehicle whose link is lost (gcs/link_health.py), whose process died (its link goes silent,
or in lockstep it stops reporting) or which left OFFBOARD is *out*: the planner plans for the
rest (it gets no observation of it and sends it no setpoint), the vehicle gets the mission's
`vehicle_failsafe` (hold, land or return, commanded if it can still be reached; its own
offboard-loss rule acts in any case), and with `rejoin: true` it is put back in OFFBOARD once
its link is healthy again and it is still flying. The mission goes on while at least
`min_vehicles` fly in the formation; below that the fleet lands. Every transition is kept, in
order, and the report says per vehicle how it ended.

Pure bookkeeping: the runner (gcs/runner.py) asks it what to do and does it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

FAILSAFE_ACTIONS = ("hold", "land", "return")


@dataclass(frozen=True)
class DegradationPolicy:
    failsafe: str = "land"
    rejoin: bool = True
    min_vehicles: int = 1
    abort_on_loss: bool = False  # on_vehicle_lost: abort (the whole run ends on the first loss)

    def __post_init__(self) -> None:
        if self.failsafe not in FAILSAFE_ACTIONS:
            raise ValueError(f"vehicle_failsafe must be one of {FAILSAFE_ACTIONS}, got {self.failsafe!r}")
        if self.min_vehicles < 1:
            raise ValueError(f"min_vehicles must be >= 1, got {self.min_vehicles}")


@dataclass
class VehicleRecord:
    id: str
    out_since_s: float | None = None  # simulated time it left the formation (None: in it)
    why: str = ""
    failsafe: str | None = None  # the action taken, and how it went
    failsafe_result: str = ""
    last_position_ned_m: list[float] | None = None
    last_mode: str = ""
    rejoins: int = 0
    at_landing: dict | None = None  # where it was and in which mode when the fleet's landing began
    history: list[tuple[float, str]] = field(default_factory=list)  # (simulated s, what happened)


class Degradation:
    def __init__(self, ids: list[str], policy: DegradationPolicy) -> None:
        if policy.min_vehicles > len(ids):
            raise ValueError(
                f"min_vehicles ({policy.min_vehicles}) is more than the fleet's {len(ids)} vehicles"
            )
        self.ids = list(ids)
        self.policy = policy
        self.records = {vid: VehicleRecord(vid) for vid in ids}
        self.errors: list[tuple[float, str]] = []  # every error of the run, in order
        self.no_rejoin: set[str] = set()  # taken out by the operator (gcs/operator_commands.py)

    @property
    def out(self) -> dict[str, tuple[float, str]]:
        """Vehicles out of the formation now: id -> (simulated time, why)."""
        return {vid: (r.out_since_s, r.why) for vid, r in self.records.items() if r.out_since_s is not None}

    def in_formation(self) -> list[str]:
        return [vid for vid in self.ids if self.records[vid].out_since_s is None]

    def drop(
        self, vid: str, t_s: float, why: str, position_ned_m=None, mode: str = "", failsafe: bool = True
    ) -> str | None:
        """Take `vid` out of the formation; returns the failsafe to command (None: already out,
        or `failsafe` False: the landing could not reach it, there is nothing more to command)."""
        r = self.records[vid]
        if r.out_since_s is not None:
            return None
        r.out_since_s, r.why = t_s, why
        r.last_position_ned_m = _floats(position_ned_m)
        r.last_mode = mode
        if not failsafe:
            r.history.append((t_s, f"lost: {why}"))
            self.error(t_s, f"{vid}: {why}")
            return None
        r.failsafe, r.failsafe_result = self.policy.failsafe, "pending"
        r.history.append((t_s, f"out of the formation: {why}; failsafe {self.policy.failsafe}"))
        self.error(t_s, f"{vid}: {why}")
        return self.policy.failsafe

    def at_landing(self, vid: str, t_s: float, position_ned_m, mode: str) -> None:
        """Where the vehicle was, and in which mode, when the fleet's landing began."""
        self.records[vid].at_landing = {
            "sim_time_s": t_s,
            "position_ned_m": _floats(position_ned_m),
            "mode": mode,
        }

    def failsafe_done(self, vid: str, t_s: float, result: str) -> None:
        r = self.records[vid]
        r.failsafe_result = result
        r.history.append((t_s, f"failsafe {r.failsafe}: {result}"))

    def may_rejoin(self, vid: str, armed: bool) -> bool:
        """Out, the mission lets it rejoin, and it is still flying (a landed vehicle stays down)."""
        r = self.records[vid]
        return self.policy.rejoin and r.out_since_s is not None and armed and vid not in self.no_rejoin

    def rejoin(self, vid: str, t_s: float) -> None:
        r = self.records[vid]
        r.history.append((t_s, f"rejoined the formation (out for {t_s - (r.out_since_s or t_s):.1f} s)"))
        r.out_since_s, r.why = None, ""
        r.rejoins += 1

    def error(self, t_s: float, text: str) -> None:
        self.errors.append((t_s, text))

    def fleet_problem(self) -> str:
        """Why the mission cannot go on ("" while it can)."""
        out = self.out
        if self.policy.abort_on_loss and out:
            vid, (_, why) = next(iter(out.items()))
            return f"{vid}: {why}; the mission says on_vehicle_lost: abort"
        flying = len(self.in_formation())
        if flying < self.policy.min_vehicles:
            return (
                f"only {flying} vehicle(s) left in the formation, fewer than min_vehicles = "
                f"{self.policy.min_vehicles}: landing the fleet"
            )
        return ""

    def report(self, ended: dict[str, str]) -> list[dict]:
        """Per vehicle: how it ended (`ended`: the runner's word, e.g. landed, lost, returning),
        what it did, in order."""
        return [
            {
                "id": vid,
                "ended": ended.get(vid, "unknown"),
                "out_of_formation": r.out_since_s is not None,
                "why": r.why or None,
                "failsafe": r.failsafe,
                "failsafe_result": r.failsafe_result or None,
                "last_position_ned_m": r.last_position_ned_m,
                "last_mode": r.last_mode or None,
                "rejoins": r.rejoins,
                "at_landing": r.at_landing,
                "history": [{"sim_time_s": t, "event": e} for t, e in r.history],
            }
            for vid, r in self.records.items()
        ]


def _floats(xs) -> list[float] | None:
    return None if xs is None else [float(x) for x in xs]


def how_it_ended(v, out: bool, handed_back: bool) -> str:
    """A vehicle's end in a word or two, from what the GCS last heard of it."""
    if handed_back:
        return "returning to launch (handed back)"
    if out and v.armed:
        return f"lost (last heard armed in {v.mode})"
    if not v.armed:
        return "landed and disarmed" if v.connected else "never heard"
    return f"still armed in {v.mode}"
