"""A minimal pymavlink controller for four emulated vehicles in lockstep (used by the benchmark
and the lockstep test). Each box pose from the mocap source starts one control period: the client
answers with one SET_ATTITUDE_TARGET per vehicle, which lets the emulator advance the next period.
"""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import common as mavlink2

from gcs.core.frames import planar_angle_to_q_ned_frd
from vehicle_bridge.codec import pack

Q0 = planar_angle_to_q_ned_frd(0.0)


class LockstepTeam:
    def __init__(self, ports: dict, host: str = "127.0.0.1"):
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.mocap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.mocap.bind((host, ports["mocap_send"]))
        self.mocap.settimeout(5.0)
        self.links = []
        for i in range(4):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((host, ports["api_send"] + i))
            s.setblocking(False)
            self.links.append((s, (host, ports["api_bind"] + i)))
        self.telemetry: dict[str, int] = {}
        self.last_z_ned = [0.0] * 4
        self.parsers = [mavlink2.MAVLink(None) for _ in range(4)]
        for p in self.parsers:
            p.robust_parsing = True

    def close(self) -> None:
        self.mocap.close()
        for s, _ in self.links:
            s.close()

    def wait_pose(self):
        """Block until the next box pose; returns its time in seconds (simulated)."""
        while True:
            data = self.mocap.recv(65535)
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "ATT_POS_MOCAP":
                    return m.time_usec * 1e-6

    def send_all(self, thrust: float) -> None:
        for i, (s, addr) in enumerate(self.links):
            s.sendto(
                pack(self.mav, self.mav.set_attitude_target_encode(0, i + 1, 1, 0x07, list(Q0), 0, 0, 0, thrust)), addr
            )

    def command_all(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        for i, (s, addr) in enumerate(self.links):
            s.sendto(pack(self.mav, self.mav.command_long_encode(i + 1, 1, cmd, 0, *p)), addr)

    def read_telemetry(self) -> None:
        """Count what the vehicles sent (by message type) and keep their altitudes."""
        for i, (s, _) in enumerate(self.links):
            while True:
                try:
                    data = s.recv(65535)
                except (BlockingIOError, OSError):
                    break
                for m in self.parsers[i].parse_buffer(data) or []:
                    kind = m.get_type()
                    self.telemetry[kind] = self.telemetry.get(kind, 0) + 1
                    if kind == "LOCAL_POSITION_NED":
                        self.last_z_ned[i] = m.z

    def fly(self, periods: int, thrust: float, arm_after: int = 120) -> tuple[float, float, float]:
        """Run ``periods`` control periods; arm and enter OFFBOARD after ``arm_after``.

        Returns (simulated seconds, wall seconds, simulated seconds after arming).
        """
        t_first = t_armed = None
        wall0 = time.perf_counter()
        t = 0.0
        for k in range(periods):
            t = self.wait_pose()
            if t_first is None:
                t_first = t
            if k == arm_after:
                self.command_all(176, 1, 6, 0)  # OFFBOARD: the stream is fresh by now
                self.command_all(400, 1)
                t_armed = t
            self.send_all(thrust if k >= arm_after else 0.0)
            if k % 10 == 0:
                self.read_telemetry()
        self.read_telemetry()
        return t - t_first, time.perf_counter() - wall0, t - (t_armed if t_armed is not None else t)
