"""A spoofer on other sockets during a lockstep mission changes nothing: NaN and future-stamped box
poses, frames forged with a wrong key at the maximum timestamp, rogue disarms and setpoints, and
1-byte datagrams at 500/s at every port of the GCS and of the emulator (the address hijack)."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import development as mavlink2

from tests.conftest import MISSION_PHASES, ROOT
from tests.integration.emulator_fixtures import emulator_config
from vehicle_bridge.codec import pack
from vehicle_bridge.signing import enable_signing

pytestmark = pytest.mark.slow
KEY = bytes(range(1, 33))


class Spoofer(threading.Thread):
    """Sends hostile datagrams from its own socket until stopped, about 500 per second in all."""

    def __init__(self, ports: dict, signed_frames: bool, start_when=lambda: True):
        """``signed_frames``: the links sign; else the spoofer starts once the GCS latched its peers and
        leaves alone the emulator's ground-station links, which no GCS latched in ``launch``."""
        super().__init__(daemon=True)
        self.ports, self.signed_frames, self.start_when = ports, signed_frames, start_when
        self.stop, self.sent = threading.Event(), 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def _mav(self, sysid: int, forged: bool):
        mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        if forged:  # a wrong key and the largest timestamp: once, one of these deafened a link for good
            enable_signing(mav, bytes(32), link_id=0)
            mav.signing.timestamp = (1 << 48) - 1000
        return mav

    def frames(self):
        """(port, datagram) pairs, one round."""
        p, out = self.ports, []
        for forged in (False, True):
            mocap = self._mav(200, forged)
            t_us = int(time.monotonic() * 1e6)
            nan_pose = mocap.att_pos_mocap_encode(t_us, [1.0, 0, 0, 0], 0.0, math.nan, math.nan)
            future = mocap.att_pos_mocap_encode(10_000_000_000, [1.0, 0, 0, 0], 0.0, 0.5, -3.0)
            out += [(p["mocap_send"], pack(mocap, nan_pose)), (p["mocap_send"], pack(mocap, future))]
            for i in range(4):
                vehicle, gcs = self._mav(i + 1, forged), self._mav(255, forged)
                armed_hb = vehicle.heartbeat_encode(2, 12, 128 | 1, 6 << 16, 4)  # "armed, in Land"
                out.append((p["api_send"] + i, pack(vehicle, armed_hb)))
                disarm = gcs.command_long_encode(i + 1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)  # forced disarm
                tilt = gcs.set_attitude_target_encode(0, i + 1, 1, 0x07, [0.5, 0.5, 0.5, 0.5], 0, 0, 0, 1.0)
                out += [(p["api_bind"] + i, pack(gcs, disarm)), (p["api_bind"] + i, pack(gcs, tilt))]
                if self.signed_frames:  # unsigned, a link nobody latched takes its first speaker: PX4's too
                    out.append((p["gcs_bind"] + i, pack(gcs, disarm)))
        for port in [p["mocap_send"], *(p[k] + i for k in ("api_send", "api_bind", "gcs_bind") for i in range(4))]:
            out += [(port, b"\x00")] * 2  # the 1-byte hijack
        return out

    def run(self) -> None:
        while not self.start_when():
            if self.stop.wait(0.05):
                return
        while not self.stop.is_set():
            round_ = self.frames()
            for port, data in round_:
                try:
                    self.sock.sendto(data, ("127.0.0.1", port))
                except OSError:
                    pass
            self.sent += len(round_)
            self.stop.wait(len(round_) / 500.0)


def gcs_commanded(out, n: int) -> bool:
    """Whether the GCS has sent a command to each of its ``n`` vehicles (so both ends have latched)."""
    from pymavlink import mavutil

    for k in range(1, n + 1):
        path = out / f"vehicle{k}.tlog"
        if not path.exists():
            return False
        log = mavutil.mavlink_connection(str(path))
        while (m := log.recv_match(type="COMMAND_LONG")) is not None and m.get_srcSystem() != 255:
            pass
        log.close()
        if m is None:
            return False
    return True


@pytest.mark.parametrize("signing", [True, False], ids=["signed", "unsigned"])
def test_a_spoofer_on_other_sockets_changes_nothing(tmp_path, signing):
    emulator = {"duration_s": 10.0}
    if signing:
        emulator["signing_key_hex"] = KEY.hex()
    # Failsafe timeouts above the few hundred ms a loaded 2-core machine stalls a lockstep run for
    # (measured: 0.2-0.5 s): the attacks, had they any effect, would still trip them well within the mission.
    slack = "\n[mission]\nstale_s = 1.0\nheartbeat_timeout_s = 5.0\n"
    cfg, ports = emulator_config(tmp_path, extra=slack, **emulator)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "launch", "--config", str(cfg), "--lockstep", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    # Signed, the spoofer starts at once: nothing unsigned may even win a first latch. Unsigned, the
    # first speaker wins by design (PX4 too), so it starts once the GCS commands its vehicles.
    spoofer = Spoofer(ports, signing, (lambda: True) if signing else lambda: gcs_commanded(out, 4))
    spoofer.start()
    try:
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        spoofer.stop.set()
        spoofer.join(2.0)
        proc.kill()
    assert proc.returncode == 0, stdout[-2000:] + stderr[-3000:]
    assert spoofer.sent > 2000, spoofer.sent
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["failsafes"] == []
    assert [p["name"] for p in summary["phases"]] == ["preflight", *MISSION_PHASES]
    assert summary["tracking"]["rms_pos_m"] < 0.02  # as clean (test_launch: 3.3 mm)
    world = summary["emulator"]
    assert world["slips"] == 0 and all(v["landed"] and not v["armed"] for v in world["vehicles"])
    box = summary["box_source"]
    assert box["peer"] == f"127.0.0.1:{ports['base'] + 31}"  # the emulator's mocap socket, never the spoofer
    assert box["other_sender"] > 100 and box["non_finite"] == box["clock_drift"] == 0


def test_the_emulator_keeps_its_partner_and_its_key(tmp_path):
    """A signing emulator link: SETUP_SIGNING unsigned or signed with another key (and the maximum
    timestamp) changes nothing; a second client on another port, even with the key, is not heard once
    the first latched (PX4 latches its partner once); the partner is obeyed throughout."""
    from tests.integration.emulator_fixtures import MavClient, running_emulator

    cfg, ports = emulator_config(tmp_path, signing_key_hex=KEY.hex())
    other_key = bytes(32)
    with running_emulator(cfg):
        partner = MavClient(ports["api_send"] + 1, ports["api_bind"] + 1, key=KEY)  # vehicle 2
        elsewhere = MavClient(ports["base"] + 35, ports["api_bind"] + 1, key=KEY)
        try:
            assert partner.command(2, 511, 33, 100_000).result == mavlink2.MAV_RESULT_ACCEPTED  # latched
            # From the partner's own address (the worst case): unsigned, then signed with another key.
            unsigned = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
            wrong = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
            enable_signing(wrong, other_key, link_id=2)  # the partner's own stream (MavClient: link 2)
            wrong.signing.timestamp = (1 << 48) - 1000
            for mav in (unsigned, wrong):
                partner.send_raw(pack(mav, mav.setup_signing_encode(2, 1, list(other_key), 0)))
            assert elsewhere.command(2, 400, 1, timeout=1.0) is None  # even with the key: not the partner
            time.sleep(0.3)
            assert partner.command(2, 400, 1).result == mavlink2.MAV_RESULT_ACCEPTED  # the key unchanged
            assert partner.wait("HEARTBEAT", 3, lambda m: m.base_mode & 128) is not None
        finally:
            for c in (partner, elsewhere):
                c.close()
