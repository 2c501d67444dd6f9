"""Preflight against PX4 as it is (fast, no PX4): the SYS_STATUS health rule, the refused HEARTBEAT
interval and the mode from CURRENT_MODE, unsigned vehicles with a signing key, the fence on start
positions; `catenary px4`'s inputs."""

import asyncio
import dataclasses
import logging
import math
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.dialects.v20 import development

from gcs.cli import main
from gcs.flight.box_source import MocapBoxSource
from gcs.flight.preflight import CURRENT_MODE, HEARTBEAT, run_preflight
from gcs.flight.px4_sitl import BoxPosePublisher, SitlError, parse_box_pose, resolve_sitl_dir
from vehicle_bridge.decode import apply_message, sensor_names, unhealthy_sensors
from vehicle_bridge.link import CommandError, LinkHealth, VehicleTelemetry
from vehicle_bridge.mavlink_link import MavlinkLink

RC = mavlink2.MAV_SYS_STATUS_SENSOR_RC_RECEIVER  # 0x10000
GYRO, GPS = mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO, mavlink2.MAV_SYS_STATUS_SENSOR_GPS
# PX4 v1.16 SITL without RC, as measured: the RC bit enabled, neither present nor healthy.
PX4_PRESENT = 0x0021_FC2F
PX4_ENABLED = PX4_PRESENT | RC
PX4_HEALTH = PX4_PRESENT


def sys_status(present, enabled, health):
    return mavlink2.MAVLink_sys_status_message(present, enabled, health, 200, 16000, 500, 90, 0, 0, 0, 0, 0, 0)


def test_health_judges_present_and_enabled_sensors_only():
    assert unhealthy_sensors(PX4_PRESENT, PX4_ENABLED, PX4_HEALTH) == 0  # no RC: not a fault
    assert unhealthy_sensors(PX4_PRESENT, PX4_ENABLED, PX4_HEALTH & ~GPS) == GPS
    assert unhealthy_sensors(PX4_PRESENT & ~GYRO, PX4_ENABLED & ~GYRO, PX4_HEALTH & ~GYRO) == 0  # absent
    assert unhealthy_sensors(PX4_PRESENT, PX4_ENABLED & ~GPS, PX4_HEALTH & ~GPS) == 0  # disabled
    t = apply_message(VehicleTelemetry(1), "SYS_STATUS", sys_status(PX4_PRESENT, PX4_ENABLED, PX4_HEALTH), 0.0)
    assert t.sensors_healthy and t.sensors_unhealthy == 0
    t = apply_message(t, "SYS_STATUS", sys_status(PX4_PRESENT, PX4_ENABLED, PX4_HEALTH & ~(GPS | GYRO)), 0.0)
    assert t.sensors_healthy is False and sensor_names(t.sensors_unhealthy) == "3D_GYRO, GPS"


class FakeLink:
    """What preflight needs of a link, PX4-like: HEARTBEAT interval refused with MAV_RESULT_FAILED."""

    def __init__(
        self, sysid, *, heard=True, unsigned=0, p_NED_m=(0.0, 0.0, -0.3), health=PX4_HEALTH, current_mode=True
    ):
        self.sysid, self.heard, self.unsigned, self.current_mode = sysid, heard, unsigned, current_mode
        self.intervals, self.params = [], []
        self.tel = apply_message(
            VehicleTelemetry(sysid, heartbeat_mono_s=time.monotonic(), p_NED_m=p_NED_m),
            "SYS_STATUS",
            sys_status(PX4_PRESENT, PX4_ENABLED, health),
            0.0,
        )

    async def wait_heartbeat(self, timeout_s):
        if not self.heard:
            await asyncio.sleep(timeout_s)
        return self.heard

    async def set_message_interval(self, message_id, interval_s):
        if message_id == HEARTBEAT or (message_id == CURRENT_MODE and not self.current_mode):
            raise CommandError(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAV_RESULT_FAILED)
        self.intervals.append((message_id, interval_s))

    async def set_param(self, name, value, integer=False):
        self.params.append(name)

    def telemetry(self):
        return self.tel

    def health(self):
        return LinkHealth(0.1, 0.01, 0.0, 100, 0, False, self.unsigned)


class FakeBox:
    state = object()

    def age_s(self):
        return 0.01


def preflight(links, **kw):
    args = dict(period_s=0.01, connect_timeout_s=1.0, stale_s=0.25, min_battery_pct=30.0, offboard_loss_action="land")
    return asyncio.run(run_preflight(links, FakeBox(), **(args | kw)))


def test_refused_heartbeat_interval_is_expected_and_logged_once(caplog):
    links = [FakeLink(i) for i in (1, 2, 3, 4)]
    with caplog.at_level(logging.INFO, logger="catenary.preflight"):
        assert preflight(links) == []
    refusals = [r for r in caplog.records if "HEARTBEAT" in r.getMessage()]
    assert len(refusals) == 1 and refusals[0].levelno == logging.INFO
    assert "sysid 1, 2, 3, 4" in refusals[0].getMessage() and "1 Hz" in refusals[0].getMessage()
    # The refusal does not stop the rest of the configuration: the parameters are still written.
    assert all(lk.params == ["COM_OBL_RC_ACT", "COM_OF_LOSS_T"] for lk in links)


def test_mode_is_requested_as_current_mode_and_a_refusal_is_logged_once(caplog):
    links = [FakeLink(1, current_mode=False), FakeLink(2), FakeLink(3, current_mode=False), FakeLink(4)]
    with caplog.at_level(logging.INFO, logger="catenary.preflight"):
        assert preflight(links) == []
    assert all((CURRENT_MODE, 0.1) in lk.intervals for lk in (links[1], links[3]))
    refusals = [r for r in caplog.records if "CURRENT_MODE (MAV_RESULT" in r.getMessage()]
    assert len(refusals) == 1 and refusals[0].levelno == logging.INFO
    assert "sysid 1, 3 refused" in refusals[0].getMessage() and "1 Hz" in refusals[0].getMessage()


def test_current_mode_updates_the_mode_and_heartbeat_the_armed_state():
    dev = development.MAVLink(None, srcSystem=1, srcComponent=1)
    hold, offboard = (4 << 16) | (3 << 24), 6 << 16
    t = apply_message(VehicleTelemetry(1), "HEARTBEAT", dev.heartbeat_encode(2, 12, 145, offboard, 4), 1.0)
    assert t.mode == "OFFBOARD" and t.armed and t.mode_mono_s == 1.0
    t = apply_message(t, "CURRENT_MODE", dev.current_mode_encode(0, hold, hold), 1.2)
    assert t.mode == "HOLD" and t.armed and t.mode_mono_s == 1.2 and t.heartbeat_mono_s == 1.0
    link = MavlinkLink("udpin:127.0.0.1:1", sysid=1)
    camera = development.MAVLink(None, srcSystem=1, srcComponent=100)
    link.datagram_received(dev.current_mode_encode(0, hold, offboard).pack(dev), ("127.0.0.1", 14580))
    link.datagram_received(camera.current_mode_encode(0, offboard, offboard).pack(camera), ("127.0.0.1", 14580))
    assert link.telemetry().mode == "HOLD" and link.health().malformed == 0


def test_an_unhealthy_sensor_is_named():
    links = [FakeLink(1, health=PX4_HEALTH & ~GPS)] + [FakeLink(i) for i in (2, 3, 4)]
    assert preflight(links) == ["sysid 1: sensors unhealthy (SYS_STATUS: GPS)"]


def test_unsigned_vehicle_with_a_key_is_named_not_silent():
    links = [FakeLink(1, heard=False, unsigned=12)] + [FakeLink(i) for i in (2, 3)] + [FakeLink(4, heard=False)]
    t0 = time.monotonic()
    problems = preflight(links)
    assert problems == [
        "sysid 1 sends unsigned MAVLink: PX4 v1.16 does not sign; remove signing_key_hex",
        "no heartbeat from sysid 4 within 1 s",
    ]
    assert time.monotonic() - t0 < 1.5


def test_vehicles_must_start_inside_the_fence():
    fence = ((-5.0, 5.0), (-1.5, 8.0))
    sih = [FakeLink(i, p_NED_m=(0.3, 0.1, d)) for i, d in ((1, -0.5), (2, 0.24), (3, -0.42), (4, -0.1))]
    assert preflight(sih, geofence=fence) == []  # SIH's EKF ground, as measured: -0.24 .. +0.5 m
    low = [FakeLink(1, p_NED_m=(0.0, 0.0, 0.55))] + [FakeLink(i) for i in (2, 3, 4)]
    (problem,) = preflight(low, geofence=((-5.0, 5.0), (0.0, 8.0)))
    assert problem.startswith("sysid 1 stands at y = 0.00 m, z = -0.55 m, outside the geofence")


def test_link_counts_unsigned_frames_from_its_vehicle_apart_from_malformed():
    link = MavlinkLink("udpin:127.0.0.1:1", sysid=1, key=bytes(32))
    px4 = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    other = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    heartbeat = lambda m: m.heartbeat_encode(2, 12, 29, 0, 3).pack(m)  # noqa: E731
    link.datagram_received(heartbeat(px4), ("127.0.0.1", 14580))
    link.datagram_received(heartbeat(other), ("127.0.0.1", 14581))
    h = link.health()
    assert h.unsigned_rejected == 1 and h.malformed == 1 and not link._heartbeat.is_set()


def test_box_pose_publisher_frames_read_back_as_the_box():
    pub = BoxPosePublisher(0.25, 0.75, theta_rad=0.1)
    box = MocapBoxSource("127.0.0.1", 0, 200)
    box.datagram_received(pub.frame(12.5), ("127.0.0.1", 1))
    s = box.state
    assert s is not None and s.t_s == pytest.approx(12.5)
    assert tuple(s.p_W_m) == pytest.approx((0.25, 0.75)) and s.theta_rad == pytest.approx(0.1)


def test_sitl_dir_and_box_pose_inputs(tmp_path):
    with pytest.raises(SitlError, match="no executable bin/px4"):
        resolve_sitl_dir(str(tmp_path))
    with pytest.raises(SitlError, match="PX4_SITL_DIR .* not a PX4 SITL tree"):
        resolve_sitl_dir(None, {"PX4_SITL_DIR": str(tmp_path)})
    with pytest.raises(SitlError, match="pass --sitl DIR or set PX4_SITL_DIR"):
        resolve_sitl_dir(None, {}, repo=tmp_path / "repo")
    assert parse_box_pose("0,0.75") == (0.0, 0.75)
    for bad in ("0", "a,b", "nan,1"):
        with pytest.raises(SitlError):
            parse_box_pose(bad)
    assert not math.isnan(dataclasses.asdict(LinkHealth(0, 0, 0, 0, 0, False))["unsigned_rejected"])


def test_px4_command_with_a_wrong_dir_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["px4", "--instances", "4", "--sitl", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("catenary px4: error: --sitl") and "not a PX4 SITL tree" in err[0]
