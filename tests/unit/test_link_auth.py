"""Links under forged frames and address hijacks, in-process (datagrams in, what the link believes out):
signatures verified before any stream state changes; peers latched on the first valid frame."""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import development as mavlink2

from sim_backend.emulator import Link, LinkFaults, RateLimitedLog
from vehicle_bridge.codec import pack
from vehicle_bridge.mavlink_link import MavlinkLink
from vehicle_bridge.signing import enable_signing, verified

KEY = bytes(range(32))
VEHICLE, GCS, ROGUE = ("127.0.0.1", 14580), ("127.0.0.1", 14540), ("127.0.0.1", 40000)


def heartbeat(mav) -> bytes:
    return pack(mav, mav.heartbeat_encode(2, 12, 0, 0, 3))


def signer(key: bytes, sysid: int = 1, timestamp: int | None = None):
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
    enable_signing(mav, key, link_id=0)
    if timestamp is not None:
        mav.signing.timestamp = timestamp
    return mav


def forged() -> bytes:
    """A heartbeat of the vehicle's stream signed with the wrong key at the maximum 48-bit timestamp."""
    return heartbeat(signer(bytes(32), timestamp=(1 << 48) - 2))


def kinds(mav, frame: bytes) -> list[str]:
    return [m.get_type() for m in mav.parse_buffer(frame) or []]


def test_plain_pymavlink_is_deafened_by_one_forged_frame_ours_is_not():
    vehicle = signer(KEY)
    plain = mavlink2.MAVLink(None, 255, 190)
    ours = verified(mavlink2)(None, 255, 190)
    for rx in (plain, ours):
        rx.robust_parsing = True
        enable_signing(rx, KEY, link_id=3)
        assert kinds(rx, heartbeat(vehicle)) == ["HEARTBEAT"]
        assert kinds(rx, forged()) == ["BAD_DATA"]
    # pymavlink 2.4.50 stored the forgery's timestamp before checking its signature: deaf for good.
    assert kinds(plain, heartbeat(vehicle)) == ["BAD_DATA"]
    assert kinds(ours, heartbeat(vehicle)) == ["HEARTBEAT"]
    assert ours.signing.timestamp < 1 << 47  # nor did the forgery move our own signing clock


def test_the_gcs_link_survives_a_forged_frame_and_latches_its_vehicle():
    link = MavlinkLink("udpin:127.0.0.1:14540", sysid=1, key=KEY)
    vehicle = signer(KEY)
    link.datagram_received(heartbeat(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)), ROGUE)  # unsigned
    link.datagram_received(forged(), ROGUE)
    assert link._peer is None and not link._heartbeat.is_set()  # nothing unauthenticated latched
    link.datagram_received(heartbeat(vehicle), VEHICLE)
    assert link._peer == VEHICLE and link._heartbeat.is_set()
    link.datagram_received(forged(), VEHICLE)
    link._heartbeat.clear()
    link.datagram_received(heartbeat(vehicle), VEHICLE)
    assert link._heartbeat.is_set()  # still hears its vehicle
    assert link.health().unsigned_rejected == 1


def test_the_gcs_link_peer_latches_once_and_a_second_source_is_flagged():
    link = MavlinkLink("udpin:127.0.0.1:14540", sysid=1)
    vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    for _ in range(50):
        link.datagram_received(b"\x00", ROGUE)  # the 1-byte hijack
    assert link._peer is None
    link.datagram_received(heartbeat(vehicle), VEHICLE)
    rogue = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    for _ in range(5):
        link.datagram_received(b"\x00", ROGUE)
        link.datagram_received(pack(rogue, rogue.heartbeat_encode(2, 12, 128, 0, 3)), ROGUE)  # "armed"
    h = link.health()
    assert link._peer == VEHICLE and not link.telemetry().armed  # the rogue's heartbeats were dropped
    assert h.other_address == 5 and h.duplicate_sysid  # but counted, and two sources are flagged


class World:
    """What the emulator's Link needs of its emulator, with every message it is handed."""

    def __init__(self):
        self.rng, self.badlog, self.t_s, self.handed = random.Random(0), RateLimitedLog(), 0.0, []

    def on_message(self, link, msg) -> None:
        self.handed.append((link.name, msg.get_type()))


def emulator_link(world, key=None, vehicle: int | None = 0) -> Link:
    return Link(world, "api1" if vehicle is not None else "mocap", 1, 1, GCS, vehicle, LinkFaults(), key)


def test_the_emulator_link_latches_its_partner_on_the_first_valid_frame():
    world = World()
    link, gcs = emulator_link(world), mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    for _ in range(500):
        link.datagram_received(b"\x00", ROGUE)  # garbage no longer redirects telemetry
    assert link.peer == GCS and not link.latched
    client = ("127.0.0.1", 50000)  # e.g. MAVSDK on udpout: its own ephemeral port
    link.datagram_received(heartbeat(gcs), client)
    assert link.peer == client and link.latched
    link.datagram_received(pack(gcs, gcs.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)), ROGUE)  # disarm
    link.datagram_received(b"\x00", ROGUE)
    assert link.peer == client and world.handed == [("api1", "HEARTBEAT")]
    assert link.stats["rx_other_address"] == 2


def test_the_emulator_link_with_a_key_latches_only_signed_frames_and_survives_forgeries():
    world = World()
    link = emulator_link(world, key=KEY)
    gcs = signer(KEY, sysid=255)
    link.datagram_received(heartbeat(mavlink2.MAVLink(None, srcSystem=255)), ROGUE)
    link.datagram_received(forged(), ROGUE)
    assert not link.latched and world.handed == []
    link.datagram_received(heartbeat(gcs), GCS)
    link.datagram_received(forged(), GCS)
    link.datagram_received(heartbeat(gcs), GCS)
    assert link.latched and world.handed == [("api1", "HEARTBEAT")] * 2


def test_the_mocap_link_never_moves():
    world = World()
    link = emulator_link(world, vehicle=None)
    gcs = mavlink2.MAVLink(None, srcSystem=255)
    link.datagram_received(heartbeat(gcs), ROGUE)
    link.datagram_received(b"\x00", ROGUE)
    assert link.peer == GCS  # the box pose keeps going where it was configured to go


def unknown_id_frame(sysid: int = 1) -> bytes:
    """An unsigned MAVLink 2 frame of a message id no dialect knows (pymavlink returns such frames
    before it checks a signature), from ``sysid``."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
    frame = bytearray(heartbeat(mav))
    frame[7:10] = (0x3FFFFF).to_bytes(3, "little")  # message id 4194303: unknown
    return bytes(frame)


def test_an_unknown_message_id_latches_no_link_even_with_a_key():
    world = World()
    link = emulator_link(world, key=KEY)
    gcs_link = MavlinkLink("udpin:127.0.0.1:14540", sysid=1, key=KEY)
    for _ in range(3):
        link.datagram_received(unknown_id_frame(255), ROGUE)
        gcs_link.datagram_received(unknown_id_frame(1), ROGUE)
    assert not link.latched and world.handed == [] and link.stats["rx_unknown"] == 3
    assert gcs_link._peer is None and gcs_link.health().malformed == 3
    vehicle = signer(KEY)
    gcs_link.datagram_received(heartbeat(vehicle), VEHICLE)
    assert gcs_link._peer == VEHICLE
