"""The status queryable, answered off the control path at a bounded rate.

Queries wait in a small Zenoh ring channel (Rust side: a flood overwrites the oldest there, with no
Python and no GIL per query). One thread polls it, replies from a cached, pre-encoded snapshot while
a token bucket allows, and drops (counts as ``refused``) what it drained beyond that; the querier of
a dropped query gets no reply, only the end of its query. The snapshot is made by the publisher
thread (``offer``); nothing here builds a document, so a reply costs one ``reply`` call.
"""

from __future__ import annotations

import logging
import threading
import time

log = logging.getLogger("catenary.telemetry")

RING = 8  # queries waiting in Zenoh; beyond, the oldest is overwritten (uncounted)
POLL_S = 0.02  # how often the ring is drained: at most RING / POLL_S queries a second reach Python
REPLIES_HZ = 20.0  # sustained replies a second, all queriers together
BURST = 10  # replies at once after a quiet spell (a few monitors joining together)


class TokenBucket:
    """At most ``rate_hz`` per second on average and ``burst`` at once; time is passed in (seconds)."""

    def __init__(self, rate_hz: float, burst: int, now_s: float = 0.0):
        if not (rate_hz > 0 and burst >= 1):
            raise ValueError("rate_hz must be > 0 and burst >= 1")
        self.rate_hz, self.burst = float(rate_hz), float(burst)
        self._tokens, self._t = float(burst), now_s

    def take(self, now_s: float) -> bool:
        """One token if there is one (True), else False; time going backwards adds nothing."""
        self._tokens = min(self.burst, self._tokens + max(0.0, now_s - self._t) * self.rate_hz)
        self._t = max(self._t, now_s)
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


class StatusServer:
    """Answers ``queryable`` (declared with a RingChannel handler) from the latest ``offer``."""

    def __init__(self, queryable, key: str, encoding, rate_hz: float = REPLIES_HZ, burst: int = BURST):
        self._queryable, self._key, self._encoding = queryable, key, encoding
        self._bucket = TokenBucket(rate_hz, burst, time.monotonic())
        self._data: bytes | None = None
        self.answered = self.refused = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="telemetry-status", daemon=True)

    def start(self) -> StatusServer:
        self._thread.start()
        return self

    def offer(self, data: bytes) -> None:
        """The encoded document to answer with from now on (a reference swap: no lock needed)."""
        self._data = data

    def close(self) -> None:
        """Stop answering; the queryable is undeclared here, after the thread stopped using it."""
        self._stop.set()
        self._thread.join(2.0)
        self._queryable.undeclare()

    def counts(self) -> dict:
        return {"answered": self.answered, "refused": self.refused}

    def _run(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self._drain()
            except Exception:  # a Zenoh error on one reply must not end status for the mission
                log.exception("telemetry: status reply failed")

    def _drain(self) -> None:
        for _ in range(RING):
            query = self._queryable.try_recv()
            if query is None:
                return
            with query:  # leaving the block ends the query, answered or not
                if self._data is not None and self._bucket.take(time.monotonic()):
                    query.reply(self._key, self._data, encoding=self._encoding)
                    self.answered += 1
                else:
                    self.refused += 1
