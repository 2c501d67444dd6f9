"""pymavlink against `catenary emulate` (its own process, loopback, free ports)."""

import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import planar_angle_to_q_ned_frd
from tests.integration.emulator_fixtures import MavClient, emulator_config, running_emulator

pytestmark = pytest.mark.slow
Q0 = planar_angle_to_q_ned_frd(0.0)
OFFBOARD = (1, 6, 0)


def stream(client, sysid, thrust, seconds, rate=20.0):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.attitude(sysid, Q0, thrust)
        time.sleep(1.0 / rate)


def test_offboard_rules_arming_and_a_parameter_that_changes_behaviour(tmp_path):
    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg):
        c = MavClient(ports["api_send"], ports["api_bind"])  # vehicle 1's API link
        try:
            hb = c.wait("HEARTBEAT", 5)
            assert hb is not None and hb.get_srcSystem() == 1 and hb.autopilot == mavlink2.MAV_AUTOPILOT_PX4
            assert hb.base_mode & 1 and not hb.base_mode & 128
            # PX4 v1.16: OFFBOARD accepted while disarmed without a stream, but ARM refused in it
            assert c.command(1, 176, *OFFBOARD).result == mavlink2.MAV_RESULT_ACCEPTED
            assert c.command(1, 400, 1).result == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
            stream(c, 1, 0.0, 1.2)
            ack = c.command(1, 176, *OFFBOARD)
            assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
            assert c.wait("HEARTBEAT", 3, lambda m: m.custom_mode == 6 << 16) is not None
            ack = c.command(1, 400, 1)
            assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
            assert c.command(1, 400, 1).result == mavlink2.MAV_RESULT_ACCEPTED  # idempotent
            # climb with thrust above hover, then stop streaming: failsafe within 1.5 s to Position
            # (COM_OBL_RC_ACT 0, PX4's default; without RC it holds its position)
            c.drain()
            z0 = c.wait("LOCAL_POSITION_NED", 2).z
            stream(c, 1, 0.62, 1.5)
            c.drain()
            z1 = c.wait("LOCAL_POSITION_NED", 2).z
            assert z1 < z0 - 0.2, (z0, z1)  # NED: up is negative z
            t_stop = time.monotonic()
            c.drain()
            hold = c.wait("HEARTBEAT", 3, lambda m: m.custom_mode == 3 << 16 and m.system_status == 5)
            assert hold is not None and time.monotonic() - t_stop < 1.5 + 1.0  # + one heartbeat period
            # COM_OF_LOSS_T set to 5 s: the same stop no longer triggers the failsafe within 2 s
            c.send(c.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 5.0, mavlink2.MAV_PARAM_TYPE_REAL32))
            echo = c.wait("PARAM_VALUE", 3, lambda m: m.param_id == "COM_OF_LOSS_T")
            assert echo is not None and echo.param_value == pytest.approx(5.0)
            stream(c, 1, 0.5, 1.2)
            assert c.command(1, 176, *OFFBOARD).result == mavlink2.MAV_RESULT_ACCEPTED
            stream(c, 1, 0.5, 0.3)
            c.drain()
            assert c.wait("HEARTBEAT", 2.5, lambda m: m.custom_mode != 6 << 16) is None
            # the rest of what clients ask for
            assert c.command(1, 512, 148).result == mavlink2.MAV_RESULT_ACCEPTED
            assert c.wait("AUTOPILOT_VERSION", 2) is not None
            c.send(c.mav.mission_request_list_encode(1, 1, 0))
            assert c.wait("MISSION_COUNT", 2).count == 0
            c.send(c.mav.param_request_list_encode(1, 1))
            names = {m.param_id for m in c.recv(1.0) if m.get_type() == "PARAM_VALUE"}
            assert {"MPC_THR_HOVER", "MC_ROLL_P", "COM_OF_LOSS_T"} <= names
            for kind in (
                "SYS_STATUS",
                "EXTENDED_SYS_STATE",
                "GLOBAL_POSITION_INT",
                "GPS_RAW_INT",
                "BATTERY_STATUS",
                "ATTITUDE_QUATERNION",
            ):
                assert c.wait(kind, 3) is not None, kind
        finally:
            c.close()


def test_signing_ignores_unsigned_commands_and_obeys_signed_ones(tmp_path):
    key = bytes(range(32))
    cfg, ports = emulator_config(tmp_path, signing_key_hex=key.hex())
    with running_emulator(cfg):
        plain = MavClient(ports["api_send"] + 1, ports["api_bind"] + 1)  # vehicle 2
        try:
            hb = plain.wait("HEARTBEAT", 5)
            assert hb is not None and hb.get_header().incompat_flags & mavlink2.MAVLINK_IFLAG_SIGNED  # it signs
            assert plain.command(2, 400, 1, timeout=1.5) is None  # unsigned: ignored, no ACK
        finally:
            plain.close()
        signed = MavClient(ports["api_send"] + 1, ports["api_bind"] + 1, key=key)
        try:
            hb = signed.wait("HEARTBEAT", 5)
            assert hb is not None and not hb.base_mode & 128
            assert signed.command(2, 400, 1).result == mavlink2.MAV_RESULT_ACCEPTED
            assert signed.wait("HEARTBEAT", 3, lambda m: m.base_mode & 128) is not None
        finally:
            signed.close()


def test_emulator_survives_garbage(tmp_path):
    """Random bytes, truncated and corrupted frames, other systems' commands, NaN setpoints."""
    import random

    cfg, ports = emulator_config(tmp_path)
    with running_emulator(cfg) as proc:
        c = MavClient(ports["api_send"], ports["api_bind"])
        rng = random.Random(7)
        try:
            good = c.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(c.mav)
            for k in range(3000):
                r = k % 6
                if r == 0:
                    c.send_raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
                elif r == 1:
                    c.send_raw(good[: rng.randrange(1, len(good))])
                elif r == 2:
                    bad = bytearray(good)
                    bad[rng.randrange(len(bad))] ^= 0xFF
                    c.send_raw(bytes(bad))
                elif r == 3:
                    c.send(c.mav.command_long_encode(9, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))  # another system
                elif r == 4:
                    c.send(c.mav.set_attitude_target_encode(0, 1, 1, 0x07, [float("nan")] * 4, 0, 0, 0, float("nan")))
                else:
                    c.send_raw(b"\xfd" + struct.pack("<BBBBBB", 9, 0, 0, 1, 1, 1) + b"\xff\xff\xff" + bytes(11))
            time.sleep(0.5)
            assert proc.poll() is None
            # still a PX4: answers, and was not armed by any of that
            hb = c.wait("HEARTBEAT", 3)
            assert hb is not None and not hb.base_mode & 128
            assert c.command(1, 400, 1).result == mavlink2.MAV_RESULT_ACCEPTED
        finally:
            c.close()
