"""ARM refused as TEMPORARILY_REJECTED is asked again; any other refusal, or the last one, stands."""

import asyncio

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from vehicle_bridge.commands import CommandVerbs
from vehicle_bridge.link import CommandError

ACCEPTED, TEMPORARILY, DENIED = (
    mavlink2.MAV_RESULT_ACCEPTED,
    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED,
    mavlink2.MAV_RESULT_DENIED,
)


class Scripted(CommandVerbs):
    def __init__(self, answers):
        self.answers, self.sent = list(answers), 0

    async def command(self, command, *params, timeout_s=0.5, retries=5):
        self.sent += 1
        return self.answers.pop(0)


def arm(link):
    asyncio.run(link.arm(wait_s=0.01))


def test_a_temporary_refusal_is_asked_again_until_accepted():
    link = Scripted([TEMPORARILY, TEMPORARILY, ACCEPTED])
    arm(link)
    assert link.sent == 3


@pytest.mark.parametrize("answers, sent", [([DENIED], 1), ([TEMPORARILY] * 4, 4)])
def test_a_denial_or_the_last_temporary_refusal_stands(answers, sent):
    link = Scripted(answers)
    with pytest.raises(CommandError) as err:
        arm(link)
    assert link.sent == sent and err.value.result == answers[-1]


def test_a_retry_waits_for_the_estimators_position_to_come_back():
    """PX4 in OFFBOARD attitude arms without a position: after a refusal the retry is sent only once
    ``ready`` holds again (here from its third look on)."""
    link, looks = Scripted([TEMPORARILY, ACCEPTED]), []

    def ready():
        looks.append(link.sent)
        return len(looks) >= 3

    asyncio.run(link.arm(wait_s=0.01, ready=ready))
    assert link.sent == 2 and looks == [1, 1, 1]


def test_a_refusal_stands_when_the_position_never_comes_back():
    link = Scripted([TEMPORARILY, ACCEPTED])
    with pytest.raises(CommandError) as err:
        asyncio.run(link.arm(wait_s=0.01, ready=lambda: False, settle_s=0.3))
    assert link.sent == 1 and err.value.result == TEMPORARILY
