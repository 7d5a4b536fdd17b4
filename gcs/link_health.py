"""When a vehicle's link counts as lost: from everything heard, not from the heartbeat alone.

A vehicle streams about 80 messages a second; its heartbeat comes at 1 Hz. On a lossy link
(20 % of datagrams lost) three heartbeats in a row go missing every couple of minutes while
the vehicle is plainly there and obeying its setpoints, so "3 s without a heartbeat" (MAVSDK's
rule) drops healthy vehicles. Here any message refreshes the link (silence over
`ANY_MESSAGE_TIMEOUT_S`: lost), and the heartbeat, which carries the mode and the armed state
the runner acts on, is still required at the longer `HEARTBEAT_TIMEOUT_S` (PX4's own data-link
loss timeout, COM_DL_LOSS_T, defaults to 10 s). At 40 % loss ten heartbeats in a row are lost
with probability 0.4^10 = 1e-4.

Wall seconds on the wall clock (a link is about the network, and at speed-up K a loaded
machine's 0.6 s hiccup would read as 0.6 K s of simulated silence); simulated seconds in
lockstep, where every message arrives at a fixed simulated time.
"""

from __future__ import annotations

from dataclasses import dataclass

ANY_MESSAGE_TIMEOUT_S = 3.0  # MAVSDK's link timeout, applied to anything heard
HEARTBEAT_TIMEOUT_S = 10.0  # PX4 COM_DL_LOSS_T's default: the heartbeat is still required


@dataclass(frozen=True)
class LinkTimeouts:
    any_message_s: float = ANY_MESSAGE_TIMEOUT_S
    heartbeat_s: float = HEARTBEAT_TIMEOUT_S

    def __post_init__(self) -> None:
        if not 0 < self.any_message_s <= self.heartbeat_s:
            raise ValueError(
                f"link timeouts: need 0 < any_message_s ({self.any_message_s}) "
                f"<= heartbeat_s ({self.heartbeat_s})"
            )


def link_silence(
    now_s: float,
    last_heard_s: float,
    last_heartbeat_s: float,
    unit: str = "s",
    timeouts: LinkTimeouts = LinkTimeouts(),
) -> str:
    """Why the link counts as lost at `now_s`, or "" while it is up. The times are on one
    clock (wall or simulated: `unit` names it in the reason); -inf means never heard."""
    heard_ago_s = now_s - last_heard_s
    if heard_ago_s > timeouts.any_message_s:
        return f"nothing heard for {heard_ago_s:.1f} {unit}"
    heartbeat_ago_s = now_s - last_heartbeat_s
    if heartbeat_ago_s > timeouts.heartbeat_s:
        return f"no heartbeat for {heartbeat_ago_s:.1f} {unit} (other messages still heard)"
    return ""
