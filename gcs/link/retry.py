"""How long the GCS waits for a command's COMMAND_ACK or a parameter's PARAM_VALUE, and how
often it asks again: a backoff sized for lossy links.

One exchange needs the request up and the reply down, so at a loss p each way a try succeeds
with probability (1 - p)^2: 0.64 at 20 %, 0.36 at 40 %. The fixed 4 tries of 0.5 s fail one
exchange in 6 at 40 % loss (0.64^4), and a preflight makes about ten per vehicle. `LOSSY_LINK`
tries 16 times (0.64^16 = 8e-4 per exchange at 40 % loss), waiting 0.5 s first (a round trip
over a 100 ms link is 0.2 s) and 1.5 times longer after each silence up to 2 s, so a slow or
congested vehicle is not flooded: at most about 28 wall s before the exchange fails. A refusal
(any result but ACCEPTED) is final and never retried.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Backoff:
    first_s: float = 0.5  # the first wait for a reply (wall s)
    factor: float = 1.5  # each further wait is this much longer ...
    max_s: float = 2.0  # ... up to this
    tries: int = 16

    def __post_init__(self) -> None:
        if not (self.first_s > 0 and self.factor >= 1.0 and self.max_s >= self.first_s and self.tries >= 1):
            raise ValueError(
                f"a backoff needs first_s > 0, factor >= 1, max_s >= first_s, tries >= 1: {self}"
            )

    def waits_s(self) -> list[float]:
        """The wait after each try, in order."""
        out, wait = [], self.first_s
        for _ in range(self.tries):
            out.append(min(wait, self.max_s))
            wait *= self.factor
        return out

    @property
    def total_s(self) -> float:
        return sum(self.waits_s())


LOSSY_LINK = Backoff()
FIXED_4_TRIES = Backoff(first_s=0.5, factor=1.0, max_s=0.5, tries=4)  # the MAVLink command protocol's usual
