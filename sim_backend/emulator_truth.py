"""The emulator's ground truth over Zenoh, under catenary/<mission_id>/truth/ (docs/telemetry.md).

Adapter module. ``on_step`` runs on the emulator's loop after each advance: it copies a few floats
when the truth is due (wall-clock rate ``[telemetry.rates_hz] truth``) or the plant logged an event
(a cable slipping off its edge, a world event) and queues them; a thread opens the session (the
GCS may not be up yet: it keeps retrying), encodes and puts, dropping on congestion.
"""

from __future__ import annotations

import logging
import math
import threading
import time

from gcs.config import ExperimentConfig, TelemetryConfig
from gcs.telemetry import schema
from gcs.telemetry.encoding import MIME, encode
from gcs.telemetry.handoff import Handoff
from gcs.telemetry.session import zenoh_config

log = logging.getLogger("catenary.emulator.truth")
_STOP = object()


def truth_publisher(cfg: ExperimentConfig, mission_id: str | None) -> TruthPublisher | None:
    """A started publisher when a mission id is given and [telemetry] enables the truth, else None."""
    t = cfg.telemetry
    if mission_id is None or not (t.enabled and t.truth):
        return None
    return TruthPublisher(t, mission_id).start()


def truth_bodies(snapshot) -> list[tuple[str, dict]]:
    """Payload bodies of the periodic truth keys from an ``on_step`` snapshot."""
    _, box, attached, tension, pull_deg, mass, inertia, contacts, cones = snapshot
    p1y, p1z = contacts[0]
    return [
        (
            "truth/box",
            {
                "p_W_m": schema.vec(box[0:2]),
                "theta_rad": schema.num(box[2]),
                "v_W_mps": schema.vec(box[3:5]),
                "omega_radps": schema.num(box[5]),
            },
        ),
        (
            "truth/estimates",
            {
                "mass_kg": schema.num(mass),
                "beta1_kgm": schema.num(inertia / p1y),
                "beta2": schema.num(p1z / p1y),
                "inertia_kgm2": schema.num(inertia),
                "p1_B_m": schema.vec(contacts[0]),
                "p2_B_m": schema.vec(contacts[1]),
                "contacts_B_m": [schema.vec(c) for c in contacts],
            },
        ),
        (
            "truth/cables",
            {
                "attached": list(attached),
                "tension_N": schema.vec(tension),
                "pull_angle_B_rad": [schema.num(math.radians(a)) for a in pull_deg],
                "edge_cones_B_rad": cones,
            },
        ),
    ]


class TruthPublisher:
    def __init__(self, tcfg: TelemetryConfig, mission_id: str):
        self.tcfg, self.prefix = tcfg, schema.prefix(mission_id)
        rate = tcfg.rates_hz.truth
        self._period = 1.0 / rate if rate > 0 else None
        self._next = 0.0
        self._events_seen = 0
        self._cones = None
        self._q = Handoff(tcfg.queue_size)
        self._seq: dict[str, int] = {}
        self._thread = threading.Thread(target=self._run, name="truth", daemon=True)

    def start(self) -> TruthPublisher:
        self._thread.start()
        return self

    def close(self) -> None:
        self._q.put(_STOP)
        self._thread.join(5.0)

    # -- on the emulator's loop ---------------------------------------------------------------------
    def on_step(self, plant) -> None:
        st = plant.state
        while self._events_seen < len(plant.events):
            t_s, text = plant.events[self._events_seen]
            self._events_seen += 1
            self._q.put(("truth/events", t_s, {"kind": "slip" if "slipped" in text else "world", "text": text}))
        now = time.monotonic()
        if self._period is None or now < self._next:
            return
        self._next = max(self._next + self._period, now)
        if self._cones is None:
            phi = math.radians(plant.params.friction_angle_deg)
            self._cones = [
                [math.radians(c.edge_cone_deg[0]) - phi, math.radians(c.edge_cone_deg[1]) + phi]
                for c in plant.params.contacts
            ]
        self._q.put(
            (
                None,
                st.t_s,
                (
                    st.t_s,
                    list(st.box),
                    list(st.attached),
                    list(st.tension_N),
                    list(st.pull_angle_B_deg),
                    plant.mass_kg,
                    plant.params.box_inertia_kgm2,
                    [tuple(c) for c in st.contact_p_B_m],
                    self._cones,
                ),
            )
        )

    # -- the thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        import zenoh

        try:
            session = zenoh.open(zenoh_config(self.tcfg, "truth"))
        except zenoh.ZError as exc:
            log.warning("ground truth not published: %s", str(exc).split(" at ")[0])
            return
        with session:
            token = session.liveliness().declare_token(f"{self.prefix}/alive/truth")
            pubs = {}
            encoding = zenoh.Encoding(MIME)
            while (item := self._q.get()) is not _STOP:
                key, t_s, data = item
                wall_s = time.time()
                for k, body in [(key, data)] if key is not None else truth_bodies(data):
                    if k not in pubs:
                        pubs[k] = session.declare_publisher(
                            f"{self.prefix}/{k}", encoding=encoding, congestion_control=zenoh.CongestionControl.DROP
                        )
                    seq = self._seq[k] = self._seq.get(k, 0) + 1
                    doc = {**schema.envelope(seq, t_s, wall_s), **body}
                    pubs[k].put(encode(doc))
            token.undeclare()
