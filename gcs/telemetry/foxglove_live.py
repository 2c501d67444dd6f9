"""`catenary monitor --foxglove`: the monitored mission served live to Foxglove.

A foxglove-sdk WebSocket server (protocol ``foxglove.websocket.v1``) on its own Context, fed by the
monitor's main loop with the documents that passed its checks (gcs.telemetry.checks): a suspect
sample never reaches the view. The channels are those of gcs.telemetry.foxglove_scene (/scene and a
JSON channel per key), the same as the run's mission.mcap. Logging hands the message to the SDK's
own threads and returns; nothing here runs inside a Zenoh callback.
"""

from __future__ import annotations

import logging

from gcs.telemetry.foxglove_scene import BoxGeometry, FoxgloveChannels

log = logging.getLogger("catenary.monitor")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


class FoxgloveLive:
    """The live server; ``log`` one checked document; ``stop`` closes the server."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, geometry: BoxGeometry = BoxGeometry()):
        import foxglove

        self.context = foxglove.Context()
        self.channels = FoxgloveChannels(self.context, geometry)
        self.server = foxglove.start_server(name="catenary", host=host, port=port, context=self.context)
        self.url = f"ws://{host}:{self.server.port}"

    def log(self, key: str, doc: dict) -> None:
        self.channels.log(key, doc)

    def stop(self) -> None:
        self.server.stop()
