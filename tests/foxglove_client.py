"""A minimal Foxglove WebSocket client for the tests (on websockets).

foxglove-sdk's server speaks the Foxglove WebSocket protocol under the subprotocol name
``foxglove.sdk.v1`` (the messages of ``foxglove.websocket.v1``; a client offering only the old name
is refused with HTTP 400), so the client offers both. The server sends a
JSON ``serverInfo``, then ``advertise`` with its channels (again as channels appear); the client
sends ``subscribe`` and receives binary Message Data frames: opcode 0x01, subscription id (u32 LE),
log time (u64 LE, ns), payload.
"""

from __future__ import annotations

import json
import struct
import time

from websockets.sync.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


class FoxgloveClient:
    """Subscribes to ``topics`` as they are advertised; ``messages[topic]`` = [(log_time_ns, payload)]."""

    def __init__(self, port: int, topics, connect_timeout_s: float = 30.0):
        end = time.monotonic() + connect_timeout_s
        while True:  # the server may still be starting
            try:
                self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=5)
                self.ws.__enter__()  # held open across calls; close() leaves it
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.2)
        self.subprotocol = self.ws.subprotocol
        self.topics = set(topics)
        self.info: dict | None = None
        self.advertised: dict[str, dict] = {}
        self.messages: dict[str, list] = {t: [] for t in self.topics}
        self._topic_of_sub: dict[int, str] = {}

    def pump(self, until=lambda c: False, timeout_s: float = 1.0) -> bool:
        """Handle frames until ``until(self)`` or ``timeout_s``; returns whether ``until`` held."""
        end = time.monotonic() + timeout_s
        while not until(self):
            left = end - time.monotonic()
            if left <= 0:
                return False
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return until(self)
            if isinstance(frame, bytes):
                assert frame[0] == MESSAGE_DATA, frame[:1]
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                self.messages[self._topic_of_sub[sub]].append((log_time, frame[13:]))
                continue
            doc = json.loads(frame)
            if doc["op"] == "serverInfo":
                self.info = doc
            elif doc["op"] == "advertise":
                subs = []
                for ch in doc["channels"]:
                    self.advertised[ch["topic"]] = ch
                    if ch["topic"] in self.topics and ch["id"] not in self._topic_of_sub:
                        self._topic_of_sub[ch["id"]] = ch["topic"]
                        subs.append({"id": ch["id"], "channelId": ch["id"]})
                if subs:
                    self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        return True

    def subscribed(self, topic: str) -> bool:
        return topic in self._topic_of_sub.values()

    def docs(self, topic: str) -> list[dict]:
        return [json.loads(p) for _, p in self.messages[topic]]

    def close(self) -> None:
        self.ws.__exit__(None, None, None)
