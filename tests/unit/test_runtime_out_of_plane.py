"""The flight runtime's measurements out of the plane: north, its velocity, pitch and heading from a
link's LOCAL_POSITION_NED and ATTITUDE_QUATERNION, and the box's north from ATT_POS_MOCAP x."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import attitude_q_ned_frd
from gcs.flight.box_source import MocapBoxSource
from gcs.flight.runtime import vehicle_input
from vehicle_bridge.link import LinkHealth, VehicleTelemetry


class FakeLink:
    def __init__(self, tel: VehicleTelemetry):
        self.sysid, self._tel = tel.sysid, tel

    def telemetry(self) -> VehicleTelemetry:
        return self._tel

    def health(self) -> LinkHealth:
        return LinkHealth(0.1, 0.01, 0.0, 10, 0, False)


def test_vehicle_input_carries_north_pitch_and_heading():
    q = attitude_q_ned_frd(0.2, -0.1, 1.3)  # yawed 1.3 rad: the planar tilt is still the thrust axis's
    tel = VehicleTelemetry(
        3, p_NED_m=(1.25, 0.5, -2.0), v_NED_mps=(-0.4, 0.1, 0.0), q_NED_FRD=q, rates_FRD_radps=(0, 0, 0)
    )
    v = vehicle_input(FakeLink(tel), 7.0)
    assert v.state is not None
    assert v.state.p_W_m.tolist() == [0.5, 2.0] and v.state.phi_rad == pytest.approx(0.2)
    assert (v.north_m, v.north_mps) == (1.25, -0.4)
    assert (v.pitch_rad, v.yaw_rad) == (pytest.approx(-0.1), pytest.approx(1.3))


def test_before_position_and_attitude_nothing_is_out_of_the_plane():
    v = vehicle_input(FakeLink(VehicleTelemetry(2)), 0.0)
    assert v.state is None and (v.north_m, v.north_mps, v.pitch_rad, v.yaw_rad) == (0.0, 0.0, 0.0, 0.0)


def test_the_box_north_is_att_pos_mocap_x():
    src = MocapBoxSource("127.0.0.1", 0, 200)
    mav = mavlink2.MAVLink(None, srcSystem=200)
    q = [1.0, 0.0, 0.0, 0.0]
    src.datagram_received(mav.att_pos_mocap_encode(1_000_000, q, -0.75, 0.5, -1.0).pack(mav), ("127.0.0.1", 1))
    assert src.state is not None and src.state.p_W_m.tolist() == [0.5, 1.0]
    assert src.north_m == pytest.approx(-0.75) and math.isfinite(src.north_m)


def test_an_ekf_ground_offset_is_removed_from_every_height():
    """[links] vehicle_ground_z_m: a vehicle whose EKF put it 0.67 m below the ground at preflight is
    seen at its true height (SIH's EKF ground is up to 0.7 m off)."""
    tel = VehicleTelemetry(
        1,
        p_NED_m=(0.0, 0.2, 0.67 - 1.5),
        v_NED_mps=(0.0, 0.0, 0.0),
        q_NED_FRD=(1.0, 0.0, 0.0, 0.0),
        rates_FRD_radps=(0, 0, 0),
    )
    dz = 0.1 - -0.67  # measured on the ground at -0.67 m, taken as 0.1 m
    v = vehicle_input(FakeLink(tel), 7.0, (0.0, dz))
    assert v.state is not None and v.state.p_W_m[1] == pytest.approx(1.5 - 0.67 + 0.77)


def test_an_ekf_origin_offset_moves_the_plane_position_not_north():
    """[links] world_origin_lla: a vehicle whose EKF origin lies 10 m west of and 0.4 m above the world
    origin is seen 10 m further west and 0.4 m higher; its north stays relative to its own start."""
    tel = VehicleTelemetry(
        1,
        p_NED_m=(0.8, 0.2, -1.5),
        v_NED_mps=(0.1, 0.3, -0.2),
        q_NED_FRD=(1.0, 0.0, 0.0, 0.0),
        rates_FRD_radps=(0, 0, 0),
    )
    v = vehicle_input(FakeLink(tel), 7.0, (-10.0, 0.4))
    assert v.state is not None and v.state.p_W_m.tolist() == pytest.approx([-9.8, 1.9])
    assert v.state.v_W_mps.tolist() == pytest.approx([0.3, 0.2]) and (v.north_m, v.north_mps) == (0.8, 0.1)
