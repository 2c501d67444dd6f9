"""What `catenary monitor` knows about one mission, and how it draws it (no I/O here)."""

from __future__ import annotations

import collections
import math
import time

from gcs.telemetry import schema
from gcs.telemetry.checks import SampleChecks, Suspect

MAX_INVALID_KEYS = 32
MAX_PENDING = 50  # events held until the first status (beyond: not kept)
ALERT_KINDS = {"failsafe", "slip"}  # the mission's own alerts (from samples that passed the checks)


class MissionView:
    """The latest payload of every key, liveliness, recent events, per-key sample gaps, and what
    failed the checks (``suspects``: kept apart, never in ``latest`` or ``events``)."""

    def __init__(self, mission_id: str):
        self.mission_id = mission_id
        self.latest: dict[str, dict] = {}
        self.alive: dict[str, bool] = {}
        self.status: dict | None = None
        self.status_source: str | None = None  # the replier whose status is used (the first one)
        self.events: collections.deque = collections.deque(maxlen=8)
        self.checks = SampleChecks(mission_id)
        self.missed = self.checks.seq.missed  # samples lost on the way (seq gaps), per key
        self.invalid: dict[str, list[str]] = {}  # the latest schema problem per key
        self.suspects: collections.deque = collections.deque(maxlen=8)  # the latest Suspects
        self.suspect_counts: collections.Counter = collections.Counter()  # per check
        # Every sample decided, in order: (key, doc, None if taken else why not), for the record.
        self.decided: collections.deque = collections.deque()
        # Events that arrived before the first status: held until it anchors their seq (a forger
        # racing the GCS's first event would otherwise be taken), or until release_pending().
        self.pending: list[tuple[str, dict]] = []
        self.pending_dropped = 0
        self._holding = True

    def flag(self, suspect: Suspect) -> None:
        self.suspects.append(suspect)
        self.suspect_counts[suspect.check] += 1
        if suspect.check == "schema" and (suspect.key in self.invalid or len(self.invalid) < MAX_INVALID_KEYS):
            self.invalid[suspect.key] = [suspect.detail]  # bounded: a forger's keys are many

    def on_sample(self, key: str, doc) -> Suspect | None:
        """Take a decoded sample; returns why it was not taken (also flagged), or None (taken, or
        held: ``decided`` says which when it is)."""
        if key == "events" and self._holding:
            if len(self.pending) < MAX_PENDING:
                self.pending.append((key, doc))
            else:  # a flood before the status: the GCS's own come again in its recent events
                self.pending_dropped += 1
            return None
        return self._take(key, doc)

    def _take(self, key: str, doc) -> Suspect | None:
        suspect = self.checks.sample(key, doc)
        self.decided.append((key, doc, suspect))
        if suspect is not None:
            self.flag(suspect)
            return suspect
        self.latest[key] = doc
        if key in ("events", "truth/events"):
            self.events.append((key, doc))
        return None

    def release_pending(self, recent: list | None = None) -> None:
        """Stop holding events: check those held, after ``recent`` (the status's history, taken
        first; a held event that is one of them is the same sample, not a repeat)."""
        self._holding = False
        recent = recent or []
        for e in recent:
            self._take("events", e)
        for key, doc in self.pending:
            if doc not in recent:
                self._take(key, doc)
        self.pending = []

    def flag_mission(self, other: str) -> Suspect | None:
        """Another mission id's GCS token appeared while this mission is followed."""
        if self.alive.get("alive/gcs") is False:
            return None  # this one has ended: a next mission is no conflict
        suspect = Suspect("alive/gcs", "second_mission", f"mission {other!r} announced while {self.mission_id} is live")
        self.flag(suspect)
        return suspect

    def on_undecodable(self, key: str, reason: str) -> Suspect:
        suspect = Suspect(key, "schema", f"{key}: {reason}")
        self.flag(suspect)
        return suspect

    def on_status(self, doc, source: str = "") -> Suspect | None:
        suspect = self.checks.status(doc, source, self.status_source)
        if suspect is not None:
            self.flag(suspect)
            return suspect
        self.status_source = source
        self.status = doc
        if self._holding:  # the first status: the GCS's recent events anchor the events' seq
            self.release_pending(doc["recent_events"] if "events" not in self.latest else [])
        return None

    def on_alive(self, token: str, alive: bool) -> None:
        self.alive[token] = alive

    def required(self) -> list[str]:
        """The periodic keys the GCS says it publishes, and the truth's when the emulator is there."""
        keys = list(self.status["keys"]) if self.status else []
        if self.alive.get("alive/truth"):
            keys += schema.TRUTH_KEYS
        return keys

    def missing(self) -> list[str]:
        if self.status is None:
            return ["status"]
        return [k for k in self.required() if k not in self.latest]

    def snapshot(self) -> dict:
        return {
            "mission_id": self.mission_id,
            "status": self.status,
            "alive": dict(sorted(self.alive.items())),
            "keys": dict(sorted(self.latest.items())),
            "missing": self.missing(),
            "missed_samples": dict(self.missed),
            "invalid": self.invalid,
            "suspect": {
                "counts": dict(self.suspect_counts),
                "recent": [{"key": x.key, "check": x.check, "detail": x.detail} for x in self.suspects],
            },
        }


def _f(x, fmt: str = "+.3f", scale: float = 1.0) -> str:
    return "-" if x is None else format(x * scale, fmt)


def _deg(x, fmt: str = "+6.1f") -> str:
    return "-" if x is None else format(math.degrees(x), fmt)


def cone_bar(angle, lo, hi, width: int = 20) -> str:
    """Where the cable's angle sits in its cone: '|' inside, '<' or '>' pinned outside."""
    if angle is None:
        return "[" + "?" * width + "]"
    if angle < lo:
        return "<" + "." * width + "]"
    if angle > hi:
        return "[" + "." * width + ">"
    k = min(width - 1, int((angle - lo) / (hi - lo) * width))
    return "[" + "." * k + "|" + "." * (width - 1 - k) + "]"


WIDE_COLUMNS = 120  # from this width on, the wide layout (one line per topic)
TAUT_N = 0.01  # a cable's allocated pull above this carries tension: only then is its cone judged
DEFAULT_CONE_MARGIN_DEG = 5.0  # [mission] cone_margin_deg's default, when the status lacks it


def cone_alarm_deg(view: MissionView) -> float:
    """The failsafe's threshold from the status (untrusted: a finite number in 0-90), else the default."""
    value = ((view.status or {}).get("config") or {}).get("cone_margin_deg")
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok and 0.0 <= value <= 90.0 else DEFAULT_CONE_MARGIN_DEG


def cable_state(t: dict, i: int, alarm_deg: float) -> str:
    """'alarm' (taut and out of its cone by more than the failsafe's margin), 'bound' (taut, at or just
    over its cone's edge: the allocator holds it there), 'slack' or 'ok'."""
    m, mag = t["cone_margin_rad"][i], t["magnitude_N"][i]
    if mag is None or not mag > TAUT_N or not t["tension_scale"] > 0.0:
        return "slack"
    if m is None:
        return "ok"
    if m < -math.radians(alarm_deg):
        return "alarm"
    return "bound" if m < math.radians(0.5) else "ok"


def render(
    view: MissionView, source: str, color: bool = False, width: int = 80, height: int | None = None
) -> list[str]:
    """The dashboard as lines of text, each at most ``width`` columns; at most ``height`` lines (the
    oldest events give way first). From WIDE_COLUMNS on, the wide layout."""
    wide = width >= WIDE_COLUMNS
    rows: list[tuple[str, str]] = []  # (text, style): styled after cutting to width
    L, now = view.latest, time.time()
    st = view.status or {}
    phase = L.get("mission/phase", {}).get("phase") or st.get("phase", "?")
    box, ref = L.get("box/state"), L.get("box/reference")
    age = f"{(now - box['wall_s']) * 1e3:.0f} ms" if box else "-"
    alive = bool(view.alive.get("alive/gcs"))
    rows.append(
        (
            f"catenary monitor  {view.mission_id}  gcs {'up' if alive else 'GONE'}  {time.strftime('%H:%M:%S')}",
            "" if alive else "red",
        )
    )
    t_m = _f(box and box["t_mission_s"], ".1f")
    digest = (st.get("config") or {}).get("digest", "-")
    tail = f"   via {source}   config {str(digest)[:19]}" if wide else ""
    rows.append((f"phase {phase:<14} t {t_m} s  age {age}{tail}", ""))
    if box and ref:
        err = f"|e| {_f(box['pos_err_m'], '.1f', 1e3)} mm  th err {_deg(box['theta_err_rad'], '+.2f')} deg"
        where = f"box y {_f(box['p_W_m'][0])} z {_f(box['p_W_m'][1])} m th {_deg(box['theta_rad'])} deg"
        if wide:
            rows.append((f"{where}   ref y {_f(ref['p_W_m'][0])} z {_f(ref['p_W_m'][1])} m   {err}", ""))
        else:
            rows.append((f"{where}  {err}", ""))
    t = L.get("tensions")
    if t:
        solve = f"solve {_f(t['solve_time_s'], '.2f', 1e3)} ms"
        active = ", ".join(t["active"]) or "-"
        resid = f"  residual {_f(t['residual_N'], '.1e')}" if wide else ""
        rows.append((f"alloc {t['status']:<14} scale {t['tension_scale']:.2f}  {solve}{resid}  active {active}", ""))
        alarm = cone_alarm_deg(view)
        for i in range(2):
            a, (lo, hi), m = t["cable_angles_B_rad"][i], t["cones_B_rad"][i], t["cone_margin_rad"][i]
            state = cable_state(t, i, alarm)
            note = {"slack": "  slack", "bound": "  at bound", "alarm": "  OUT OF CONE"}.get(state, "")
            text = (
                f"cable {i + 1} |T| {_f(t['magnitude_N'][i], '5.2f')} N  {_deg(a)} deg in "
                f"[{math.degrees(lo):.0f}, {math.degrees(hi):.0f}] {cone_bar(a, lo, hi, 20 if wide else 12)} "
                f"{_deg(m, '+.1f')}{note}"
            )
            rows.append((text, {"alarm": "red", "bound": "yellow"}.get(state, "")))
    rows += [(x, "") for x in _estimate_rows(L.get("estimates"), L.get("truth/estimates"), wide)]
    rows.append(("veh mode       arm  battery       link  loss    hb    thrust tilt", ""))
    for n in schema.VEHICLES:
        v, sp, h = L.get(f"vehicle/{n}/state"), L.get(f"vehicle/{n}/setpoint"), L.get(f"link/{n}/health")
        if v is None:
            continue
        batt = f"{_f(v['battery_V'], '.1f')} V {_f(v['battery_pct'], '3.0f')} %"
        ok = bool(h and h["alive"])
        loss = f"{h['packet_loss'] * 100:4.1f}%" if h else "-"
        hb = f"{_f(h['heartbeat_age_s'], '.1f')} s" if h else "-"
        rows.append(
            (
                f" {n}  {str(v['mode'])[:10]:<10} {'yes' if v['armed'] else 'no':<4} {batt:<13} "
                f"{'ok' if ok else 'LOST':<5} {loss:<7} {hb:<5} {_f(sp and sp['thrust_norm'], '.2f'):<6} "
                f"{_deg(sp and sp['tilt_rad'], '+.1f')}",
                "" if ok else "red",
            )
        )
    if view.missed:
        rows.append((f"lost {sum(view.missed.values())} samples on the way (congestion drops)", ""))
    events = []
    for key, ev in view.events:
        who = f" vehicle {ev['vehicle']}" if ev.get("vehicle") else ""
        truth = "truth " if key.startswith("truth") else ""
        events.append(
            (
                f" {_f(ev['t_s'], '7.2f')} s {truth}{ev['kind']:<9}{who} {ev['text']}",
                "red" if ev["kind"] in ALERT_KINDS else "",
            )
        )
    suspects = [(x, "yellow") for x in suspect_lines(view)]
    room = None if height is None else max(0, height - len(rows) - 1 - len(suspects))
    shown = events[-6:] if room is None else (events[-min(6, room) :] if room else [])
    rows.append(
        (
            "events"
            + ("" if events else "  (none yet)")
            + (f"  ({len(events) - len(shown)} older)" if len(events) > len(shown) else ""),
            "",
        )
    )
    rows += shown + suspects
    if height is not None:
        rows = rows[:height]
    paint = {"red": "\x1b[31m{}\x1b[0m", "yellow": "\x1b[33m{}\x1b[0m"}
    return [paint[style].format(text[:width]) if color and style else text[:width] for text, style in rows]


def _estimate_rows(e: dict | None, truth: dict | None, wide: bool) -> list[str]:
    if not e:
        return []
    if e["mass_kg"] is None:
        return [f"estim none ({e['law']} law)"]

    def est(name, label, fmt):
        value, true = e.get(name), (truth or {}).get(name)
        if isinstance(value, list):  # a contact (y, z)
            text = "[" + ", ".join(f"{x:{fmt}}" for x in value) + "]"
            tv = " (truth [" + ", ".join(f"{x:{fmt}}" for x in true) + "])" if true else ""
            return f"{label} {text}{tv}"
        tv = f" (truth {true:{fmt}})" if true is not None else ""
        return f"{label} {value:{fmt}}{tv}"

    at = f"  AT BOUND: {', '.join(e['at_bound'])}" if e["at_bound"] else ""
    first = [est("mass_kg", "m [kg]", ".4f")]
    if e.get("inertia_kgm2") is None:
        return ["estim " + "   ".join(first) + at]
    first.append(est("inertia_kgm2", "J [kg m2]", ".3f"))
    contacts = [est("p1_B_m", "p1 [m]", "+.3f"), est("p2_B_m", "p2 [m]", "+.3f")]
    if wide:
        return ["estim " + "   ".join(first + contacts) + at]
    return ["estim " + "  ".join(first) + at, *("      " + c for c in contacts)]


def suspect_lines(view: MissionView) -> list[str]:
    """What failed the checks: not the mission's data, possibly someone else's on its keys."""
    if not view.suspect_counts:
        return []
    counts = ", ".join(f"{k} {n}" for k, n in sorted(view.suspect_counts.items()))
    lines = [f"SUSPECT {sum(view.suspect_counts.values())} not from this mission's GCS, not shown above ({counts})"]
    lines += [f"  suspect {x.key}: {x.check}: {x.detail}" for x in list(view.suspects)[-4:]]
    return lines
