"""How long the GCS waits for a command's COMMAND_ACK or a parameter's PARAM_VALUE, and how
often it asks again: a backoff sized for lossy links.

One exchange needs the request up and the reply down, so at a loss p each way a try succeeds
with probability (1 - p)^2: 0.64 at 20 %, 0.36 at 40 %. The fixed 4 tries of 0.5 s fail one
exchange in 6 at 40 % loss (0.64^4), and a preflight makes about ten per vehicle. `LOSSY_LINK`
tries 16 times (0.64^16 = 8e-4 per exchange at 40 % loss), waiting 0.5 s first (a round trip
over a 100 ms link is 0.2 s) and 1.5 times longer after each silence up to 2 s, so a slow or
congested vehicle is not flooded: at most about 28 wall s before the exchange fails for a
vehicle that is silent. A refusal (any result but ACCEPTED) is final and never retried.

While the vehicle is still heard (anything from it within `HEARD_RECENTLY_WALL_S`), silence
about one exchange is loss, not a dead vehicle: the exchange goes on to `tries_while_heard`
tries (40: 0.64^40 = 2e-8 per exchange at 40 % loss, where a mission of about 60 exchanges
with 16 tries failed about one run in 20). A vehicle that has gone quiet still fails after
`tries`, so a lost or killed vehicle costs no more time than before.
"""

from __future__ import annotations

from dataclasses import dataclass

HEARD_RECENTLY_WALL_S = 2.0  # 160 messages at a vehicle's ~80/s: 1e-60 to lose them all at 40 %


@dataclass(frozen=True)
class Backoff:
    first_s: float = 0.5  # the first wait for a reply (wall s)
    factor: float = 1.5  # each further wait is this much longer ...
    max_s: float = 2.0  # ... up to this
    tries: int = 16  # tries for a vehicle that has gone quiet
    tries_while_heard: int | None = 40  # tries while the vehicle is heard (None: `tries`)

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
        """The wait after each try, in order (`tries` of them; default: the quiet vehicle's)."""
        out, wait = [], self.first_s
        for _ in range(self.tries if tries is None else tries):
            out.append(min(wait, self.max_s))
            wait *= self.factor
        return out

    def total_of_s(self, tries: int) -> float:
        """The wall seconds `tries` tries wait in all."""
        return sum(self.waits_s(tries))

    @property
    def total_s(self) -> float:
        """How long a quiet vehicle's exchange takes to fail."""
        return sum(self.waits_s())

    @property
    def total_while_heard_s(self) -> float:
        return sum(self.waits_s(self.most_tries))


LOSSY_LINK = Backoff()
# The MAVLink command protocol's usual:
FIXED_4_TRIES = Backoff(first_s=0.5, factor=1.0, max_s=0.5, tries=4, tries_while_heard=None)
