"""Link health from everything heard (gcs/link_health.py) and the lossy-link backoff
(gcs/link/retry.py): the rules a lossy link meets, checked on their own."""

from __future__ import annotations

import math

import pytest

from gcs.link.retry import FIXED_4_TRIES, LOSSY_LINK, Backoff
from gcs.link_health import ANY_MESSAGE_TIMEOUT_S, HEARTBEAT_TIMEOUT_S, LinkTimeouts, link_silence

pytestmark = pytest.mark.faults  # the fault tier: ./scripts/test.sh -m faults


def test_any_message_keeps_the_link_up_while_heartbeats_are_lost():
    # Five heartbeats in a row lost (20 % loss does this now and then), telemetry still coming.
    assert link_silence(now_s=105.0, last_heard_s=104.9, last_heartbeat_s=100.0) == ""


def test_the_heartbeat_is_still_required_at_the_longer_timeout():
    why = link_silence(now_s=100.0 + HEARTBEAT_TIMEOUT_S + 0.5, last_heard_s=110.4, last_heartbeat_s=100.0)
    assert why.startswith("no heartbeat for 10.5 s") and "other messages still heard" in why


def test_silence_of_everything_is_a_lost_link_after_the_short_timeout():
    why = link_silence(
        now_s=50.0, last_heard_s=50.0 - ANY_MESSAGE_TIMEOUT_S - 0.2, last_heartbeat_s=49.0, unit="simulated s"
    )
    assert why == "nothing heard for 3.2 simulated s"
    assert link_silence(now_s=50.0, last_heard_s=-math.inf, last_heartbeat_s=-math.inf).startswith(
        "nothing heard"
    )


def test_link_timeouts_must_be_ordered():
    with pytest.raises(ValueError, match="any_message_s"):
        LinkTimeouts(any_message_s=12.0, heartbeat_s=10.0)


def test_the_lossy_link_backoff_grows_to_its_cap_and_fails_rarely_at_40_percent_loss():
    waits = LOSSY_LINK.waits_s()
    assert waits[:4] == pytest.approx([0.5, 0.75, 1.125, 1.6875]) and max(waits) == 2.0
    assert all(a <= b for a, b in zip(waits, waits[1:]))
    # One exchange at 40 % loss each way: a try gets through and back with 0.6^2.
    p_fail = (1 - 0.6**2) ** LOSSY_LINK.tries
    assert p_fail < 1e-3
    assert (1 - 0.6**2) ** FIXED_4_TRIES.tries > 0.15  # what the issue measured failing
    assert LOSSY_LINK.total_s < 30.0  # a dead vehicle's command fails within half a minute
    # While the vehicle is heard, loss is what silences an exchange: it goes on longer, so a
    # mission's ~60 exchanges at 40 % loss all get through but in about 1 run of 1e10.
    assert 60 * (1 - 0.6**2) ** LOSSY_LINK.most_tries < 1e-9
    assert LOSSY_LINK.total_while_heard_s <= 30.0


def test_a_backoff_that_makes_no_sense_is_refused():
    with pytest.raises(ValueError, match="tries >= 1"):
        Backoff(tries=0)
    with pytest.raises(ValueError, match="tries_while_heard >= tries"):
        Backoff(tries=16, tries_while_heard=4)


def test_a_takeoff_refused_for_now_is_retried_after_arming_again_even_when_the_reason_was_lost():
    # At 40 % loss PX4's "Takeoff denied: disarmed" STATUSTEXT and the heartbeat that shows the
    # vehicle disarmed may both be lost: TEMPORARILY_REJECTED alone is reason to arm again.
    from gcs.fleet import VehicleState
    from gcs.link.vehicle_link import CommandFailed
    from gcs.phases import takeoff_refusal_may_pass

    v = VehicleState(id="uav1", sysid=1)
    v.armed = True  # what the last heartbeat that got through said
    refusal = CommandFailed("uav1", "MAV_CMD_NAV_TAKEOFF", "TEMPORARILY_REJECTED")
    assert takeoff_refusal_may_pass(refusal, v)
    denied = CommandFailed("uav1", "MAV_CMD_NAV_TAKEOFF", "DENIED")
    assert not takeoff_refusal_may_pass(denied, v)  # a bad altitude: final
    failed = CommandFailed("uav1", "MAV_CMD_NAV_TAKEOFF", "FAILED")
    assert not takeoff_refusal_may_pass(failed, v)  # ArduPilot's FAILED without evidence
    v.status_texts.append((1.0, 2, "Takeoff denied: disarmed"))
    assert takeoff_refusal_may_pass(failed, v)
