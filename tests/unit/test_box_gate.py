"""The box pose: only the configured sender's plausible poses reach the filter (gcs.core.pose_gate, the
mocap box source in-process: datagrams in, state and counts out)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.pose_gate import REASONS, PoseGate
from gcs.flight.box_source import MocapBoxSource
from vehicle_bridge.codec import pack
from vehicle_bridge.signing import enable_signing

LEVEL = (1.0, 0.0, 0.0, 0.0)
MOCAP = ("127.0.0.1", 14590)
KEY = bytes(range(32))


def fed(gate: PoseGate, n: int = 10, dt: float = 0.01) -> PoseGate:
    """``gate`` after n poses at rest, 10 ms apart on both clocks (stamps 100 s ahead of local)."""
    for k in range(n):
        assert gate.check(100.0 + k * dt, k * dt, (0.0, 0.5, -1.0), LEVEL) is None
    return gate


def test_plausible_poses_pass_and_each_refusal_is_named_and_counted():
    g = fed(PoseGate())
    t, local = 100.1, 0.1  # the next pose, 10 ms after the last
    assert g.check(t, local, (0.0, 0.5, math.nan), LEVEL) == "non_finite"
    assert g.check(t, local, (0.0, 0.5, -1.0), (math.inf, 0, 0, 0)) == "non_finite"
    assert g.check(t, local, (0.0, 0.5, -1.0), (0.5, 0.0, 0.0, 0.0)) == "quaternion_norm"
    assert g.check(100.05, local, (0.0, 0.5, -1.0), LEVEL) == "stamp_not_increasing"
    assert g.check(10_100.0, local, (0.0, 0.5, -1.0), LEVEL) == "clock_drift"  # stamped 10000 s ahead
    assert g.check(t, local, (0.0, 1.0, -1.0), LEVEL) == "position_jump"  # 0.5 m in 10 ms
    half_turn = (math.cos(0.5), math.sin(0.5), 0.0, 0.0)
    assert g.check(t, local, (0.0, 0.5, -1.0), half_turn) == "angle_jump"  # 1 rad in 10 ms
    assert g.check(t, local, (0.0, 0.51, -1.0), LEVEL) is None  # 1 m/s
    assert g.accepted == 11
    assert g.counts == {**dict.fromkeys(REASONS, 0), "non_finite": 2, "quaternion_norm": 1} | {
        "stamp_not_increasing": 1,
        "clock_drift": 1,
        "position_jump": 1,
        "angle_jump": 1,
    }


def test_lockstep_follows_the_source_clock_in_bounded_steps():
    g = fed(PoseGate(follow_source_clock=True))
    assert g.check(150.0, 0.1, (0.0, 0.5, -1.0), LEVEL) == "stamp_step"  # 50 s in one step
    assert g.check(100.5, 0.1, (0.0, 0.5, -1.0), LEVEL) is None  # ahead of the local clock: by design
    assert g.check(101.4, 0.11, (0.0, 0.5, -1.0), LEVEL) is None


def test_a_source_clock_running_slow_is_followed_a_jump_is_not():
    """Real time: an emulator falling behind real time by 1 % is followed for minutes; 0.6 s at once is not."""
    g = PoseGate()
    for k in range(30_000):  # 300 s at 100 Hz, the source losing 10 ms per second
        local = k * 0.01
        assert g.check(local * 0.99, local, (0.0, 0.5, -1.0), LEVEL) is None, k
    assert g.check(300.0 * 0.99 + 0.6, 300.0, (0.0, 0.5, -1.0), LEVEL) == "clock_drift"
    fast = PoseGate()  # stamps walking 10 % ahead of the local clock: refused within seconds
    refused = [fast.check(k * 0.011, k * 0.01, (0.0, 0.5, -1.0), LEVEL) for k in range(1500)]
    assert "clock_drift" in refused[:1200] and refused[-1] == "clock_drift"


finite = st.floats(-1e3, 1e3)
anything = st.floats(allow_nan=True, allow_infinity=True)
# Mostly hostile, often plausible: so that both branches of the property are exercised.
stamp = st.one_of(anything, st.floats(100.0, 100.8))
coordinate = st.one_of(anything, st.floats(-1.2, 0.6))
scalar = st.one_of(anything, st.floats(0.9, 1.1))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(stamp, coordinate, coordinate, coordinate, scalar), min_size=1, max_size=40))
def test_whatever_arrives_the_accepted_poses_are_finite_increasing_and_bounded(poses):
    """Property: hostile poses never let a non-finite value, a stamp that goes back, a stamp far from
    the local clock or a jump faster than the limits through."""
    g = fed(PoseGate())
    last_t, last_p = 100.09, (0.0, 0.5, -1.0)
    for k, (t, x, y, z, w) in enumerate(poses):
        local = 0.1 + 0.01 * k
        q = (w, 0.0, 0.0, 0.0)
        if g.check(t, local, (x, y, z), q) is None:
            assert all(math.isfinite(v) for v in (t, x, y, z, w))
            assert t > last_t and abs((t - local) - 100.0) <= 0.5 + 0.05 * local + 1e-9  # 5 % slew
            assert math.dist((x, y, z), last_p) <= 20.0 * (t - last_t) + 1e-9
            last_t, last_p = t, (x, y, z)
    assert g.accepted + sum(g.counts.values()) == 10 + len(poses)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(finite, finite), min_size=1, max_size=30))
def test_a_refused_pose_changes_nothing_but_its_counter(junk):
    """Property: after any run of refused poses, the next genuine pose is judged as if they never came."""
    g = fed(PoseGate())
    for t, y in junk:
        if not (100.09 < t and abs(t - 100.1) < 0.5 and abs(y - 0.5) < 0.2):
            g.check(t, 0.1, (0.0, y, -1.0), (2.0, 0.0, 0.0, 0.0))  # never a unit quaternion: refused
    assert g.accepted == 10
    assert g.check(100.1, 0.1, (0.0, 0.5, -1.0), LEVEL) is None


# -- the adapter: sender, signature, gate ------------------------------------------------------------


def pose(mav, t_s: float, y: float = 0.5, z_up: float = 1.0, q=LEVEL) -> bytes:
    return pack(mav, mav.att_pos_mocap_encode(int(t_s * 1e6), list(q), 0.0, y, -z_up))


def test_only_the_mocap_sysid_from_the_latched_sender_is_accepted():
    src = MocapBoxSource("127.0.0.1", 0, 200)
    mocap, other = mavlink2.MAVLink(None, srcSystem=200), mavlink2.MAVLink(None, srcSystem=7)
    src.datagram_received(pose(other, 1.0), MOCAP)  # another system: ignored, and it latches nothing
    src.datagram_received(pose(mocap, 1.0), MOCAP)
    assert src.state is not None and src.state.t_s == pytest.approx(1.0)
    src.datagram_received(pose(mocap, 1.01, y=0.6), ("127.0.0.1", 40000))  # the right sysid from elsewhere
    src.datagram_received(b"\xfd", ("127.0.0.1", 40000))  # the 1-byte hijack: dropped unparsed
    src.datagram_received(b"\xfd", MOCAP)
    assert src.state.p_W_m[0] == pytest.approx(0.5)
    src.datagram_received(pose(mocap, 1.02, y=0.51), MOCAP)
    assert src.state.p_W_m[0] == pytest.approx(0.51)
    h = src.health()
    assert (h.accepted, h.other_system, h.other_sender, h.malformed, h.peer) == (2, 1, 2, 1, "127.0.0.1:14590")


def test_a_nan_or_future_pose_never_reaches_the_filter():
    src = MocapBoxSource("127.0.0.1", 0, 200)
    mav = mavlink2.MAVLink(None, srcSystem=200)
    for k in range(5):
        src.datagram_received(pose(mav, 1.0 + 0.01 * k), MOCAP)
    good = src.state
    src.datagram_received(pose(mav, 1.05, y=math.nan), MOCAP)
    for k in range(20):
        src.datagram_received(pose(mav, 10_000.0 + k), MOCAP)  # the poses that once jumped the phase
    assert src.state is good
    src.datagram_received(pose(mav, 1.06, y=0.5), MOCAP)
    s = src.state
    assert s.t_s == pytest.approx(1.06) and all(map(math.isfinite, (*s.v_W_mps, s.omega_radps)))
    h = src.health()
    assert (h.non_finite, h.clock_drift, h.accepted) == (1, 20, 6)


def test_with_a_key_only_poses_signed_with_it_count():
    src = MocapBoxSource("127.0.0.1", 0, 200, key=KEY)
    plain, rogue, signed = (mavlink2.MAVLink(None, srcSystem=200) for _ in range(3))
    enable_signing(rogue, bytes(32), 1)
    rogue.signing.timestamp = (1 << 48) - 1  # the maximum: once, this deafened the stream for good
    enable_signing(signed, KEY, 1)
    src.datagram_received(pose(plain, 1.0), MOCAP)
    src.datagram_received(pose(rogue, 1.0), MOCAP)
    assert src.state is None and src.peer is None  # neither latched the sender
    src.datagram_received(pose(signed, 1.0), MOCAP)
    src.datagram_received(pose(signed, 1.01), MOCAP)
    h = src.health()
    assert src.state is not None and src.state.t_s == pytest.approx(1.01)
    assert (h.unsigned, h.bad_signature, h.accepted) == (1, 1, 2)
