"""A vehicle is alive while its autopilot reports its status: a lost 1 Hz HEARTBEAT on a lossy link
is covered by CURRENT_MODE (PX4: 2 Hz), so the link-lost failsafe does not fire on one lost frame."""

import math
import time

from gcs.flight.runtime import status_age_s
from vehicle_bridge.link import VehicleTelemetry


def test_a_recent_current_mode_keeps_a_vehicle_with_an_old_heartbeat_alive():
    now = time.monotonic()
    tel = VehicleTelemetry(1, heartbeat_mono_s=now - 2.0, mode_mono_s=now - 0.3)
    assert 0.3 <= status_age_s(tel, heartbeat_age_s=2.0) < 1.0


def test_silence_is_the_oldest_of_both():
    now = time.monotonic()
    tel = VehicleTelemetry(1, heartbeat_mono_s=now - 4.0, mode_mono_s=now - 4.0)
    assert status_age_s(tel, heartbeat_age_s=4.0) >= 4.0
    assert status_age_s(VehicleTelemetry(1), heartbeat_age_s=math.inf) == math.inf
