"""How long the GCS waits for a command's COMMAND_ACK or a parameter's PARAM_VALUE, and how
often it asks again: a backoff sized for lossy links.

One exchange needs the request up and the reply down, so at a loss p each way a try succeeds
with probability (1 - p)^2: 0.64 at 20 %, 0.36 at 40 %. The fixed 4 tries of 0.5 s fail one
exchange in 6 at 40 % loss (0.64^4), and a preflight makes about fifteen per vehicle.

Two cases, told apart by whether anything else is heard from the vehicle (a vehicle streams
~80 messages a second; `HEARD_RECENTLY_WALL_S`):
- The vehicle is heard: the silence about this exchange is loss, not a busy or gone vehicle,
  so the GCS asks again every `first_s` (0.5 s; a round trip over a 100 ms link is 0.2 s), up
  to `tries_while_heard` tries (60, 30 s: 0.64^60 = 2e-12 per exchange at 40 % loss). A growing
  wait here only slows a lossy preflight down: measured at 40 % loss, 25-50 s of preflight
  with the growing waits (about 2.8 s per exchange against 1.4 s).
- The vehicle is quiet: waits grow 1.5 times after each silence up to `max_s` (2 s), so a slow
  or congested vehicle is not flooded, and the exchange fails after `tries` (16, about 28 s):
  a lost or killed vehicle costs what it did.
A refusal (any result but ACCEPTED) is final and never retried.
"""

from __future__ import annotations

from dataclasses import dataclass

HEARD_RECENTLY_WALL_S = 2.0  # 160 messages at a vehicle's ~80/s: 1e-64 to lose them all at 40 %


@dataclass(frozen=True)
class Backoff:
    first_s: float = 0.5  # the first wait for a reply (wall s)
    factor: float = 1.5  # each further wait is this much longer ...
    max_s: float = 2.0  # ... up to this
    tries: int = 16  # tries for a vehicle that has gone quiet
    tries_while_heard: int | None = 60  # tries, `first_s` apart, while it is heard (None: `tries`)

    def __post_init__(self) -> None:
        if not (self.first_s > 0 and self.factor >= 1.0 and self.max_s >= self.first_s and self.tries >= 1):
            raise ValueError(
                f"a backoff needs first_s > 0, factor >= 1, max_s >= first_s, tries >= 1: {self}"
            )
        if self.tries_while_heard is not None and self.tries_while_heard < self.tries:
            raise ValueError(f"a backoff needs tries_while_heard >= tries (or None): {self}")

    @property
    def most_tries(self) -> int:
        return self.tries if self.tries_while_heard is None else self.tries_while_heard

    def waits_s(self, tries: int | None = None) -> list[float]:
        """The wait after each try of a quiet vehicle, in order (`tries` of them by default)."""
        out, wait = [], self.first_s
        for _ in range(self.tries if tries is None else tries):
            out.append(min(wait, self.max_s))
            wait *= self.factor
        return out

    @property
    def total_s(self) -> float:
        """How long a quiet vehicle's exchange takes to fail."""
        return sum(self.waits_s())

    @property
    def total_while_heard_s(self) -> float:
        """How long an exchange with a vehicle that is heard but never answers takes to fail."""
        return self.most_tries * self.first_s


LOSSY_LINK = Backoff()
# The MAVLink command protocol's usual:
FIXED_4_TRIES = Backoff(first_s=0.5, factor=1.0, max_s=0.5, tries=4, tries_while_heard=None)
