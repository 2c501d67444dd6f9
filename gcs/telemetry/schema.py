"""Telemetry keys and payloads, schema version 1 (documented in docs/telemetry.md).

Every payload is a document with an envelope (``schema``, ``seq`` per key, ``t_s`` the box pose
time, ``wall_s`` the GCS's Unix time when the tick was handed over, and from the GCS ``mission_id``)
and the fields below. Numbers
that are not finite (NaN, infinity) are sent as null. ``SCHEMA`` is what ``validate`` checks and
what docs/telemetry.md lists; a test keeps the two in step.
"""

from __future__ import annotations

import math
import re

from gcs.core.frames import q_ned_frd_to_planar_angle
from gcs.core.records import MissionEvent, TickRecord

VERSION = 1
ROOT = "catenary"

# Key (relative to catenary/<mission_id>/, <n> = vehicle 1-4) -> field -> type ("?" = or null).
ENVELOPE = {"schema": "int", "seq": "int", "t_s": "num", "wall_s": "num"}
ENVELOPE_OPTIONAL = {"mission_id": "str"}  # checked when present (the GCS sends it, the truth does not)
SCHEMA: dict[str, dict[str, str]] = {
    "box/state": {
        "t_mission_s": "num",
        "phase": "str",
        "p_W_m": "vec",
        "theta_rad": "num",
        "v_W_mps": "vec",
        "omega_radps": "num",
        "pos_err_m": "num",
        "theta_err_rad": "num",
        "out_of_plane_m": "num",
    },
    "box/reference": {
        "t_mission_s": "num",
        "p_W_m": "vec",
        "v_W_mps": "vec",
        "a_W_mps2": "vec",
        "theta_rad": "num",
        "omega_radps": "num",
        "alpha_radps2": "num",
    },
    "wrench": {"law": "str", "kind": "str", "request": "vec", "units": "list"},
    "tensions": {
        "T_B_N": "list",
        "magnitude_N": "vec",
        "allocated_B_N": "list",
        "tension_scale": "num",
        "status": "str",
        "residual_N": "num?",
        "active": "list",
        "solve_time_s": "num",
        "cable_angles_B_rad": "vec",
        "cones_B_rad": "list",
        "cone_margin_rad": "vec",
        "inside_cones": "bool",
    },
    "estimates": {
        "law": "str",
        "mass_kg": "num?",
        "inertia_kgm2": "num?",
        "p1_B_m": "vec?",
        "p2_B_m": "vec?",
        "beta1_kgm": "num?",
        "beta2": "num?",
        "bounds": "dict?",
        "at_bound": "list",
    },
    "vehicle/<n>/state": {
        "n": "int",
        "sysid": "int",
        "p_W_m": "vec",
        "v_W_mps": "vec",
        "phi_rad": "num",
        "omega_radps": "num",
        "mode": "str",
        "armed": "bool",
        "system_status": "int",
        "landed_state": "int",
        "battery_V": "num?",
        "battery_pct": "num?",
        "sensors_healthy": "bool?",
        "out_of_plane_m": "num?",
    },
    "vehicle/<n>/setpoint": {
        "n": "int",
        "sysid": "int",
        "sent": "bool",
        "q_NED_FRD": "list?",
        "thrust_norm": "num?",
        "tilt_rad": "num?",
    },
    "link/<n>/health": {
        "n": "int",
        "sysid": "int",
        "alive": "bool",
        "heartbeat_age_s": "num?",
        "telemetry_age_s": "num?",
        "packet_loss": "num",
        "received": "int",
        "malformed": "int",
        "duplicate_sysid": "bool",
    },
    "mission/phase": {"phase": "str", "t_mission_s": "num?"},
    "events": {"kind": "str", "text": "str", "vehicle": "int?"},
    "truth/box": {"p_W_m": "vec", "theta_rad": "num", "v_W_mps": "vec", "omega_radps": "num"},
    "truth/estimates": {
        "mass_kg": "num",
        "beta1_kgm": "num",
        "beta2": "num",
        "inertia_kgm2": "num",
        "p1_B_m": "vec",
        "p2_B_m": "vec",
        "contacts_B_m": "list",
    },
    "truth/cables": {"attached": "list", "tension_N": "vec", "pull_angle_B_rad": "list", "edge_cones_B_rad": "list"},
    "truth/events": {"kind": "str", "text": "str"},
}
# Answered by the queryable catenary/<mission_id>/status (no seq: it is not a stream).
STATUS = {
    "schema": "int",
    "mission_id": "str",
    "phase": "str",
    "t_mission_s": "num?",
    "config": "dict",
    "health": "dict",
    "keys": "list",
    "recent_events": "list",
    "started_unix_s": "num",
    "wall_s": "num",
}
# Liveliness tokens (catenary/<mission_id>/alive/...): the GCS, each vehicle link while its heartbeat
# is fresh, and the emulator's truth.
ALIVE = ("alive/gcs", "alive/link/<n>", "alive/truth")

# Rate groups of TelemetryRatesConfig -> the keys each covers.
VEHICLES = (1, 2, 3, 4)
GROUPS = {
    "box_state": ("box/state",),
    "box_reference": ("box/reference",),
    "wrench": ("wrench",),
    "tensions": ("tensions",),
    "estimates": ("estimates",),
    "vehicle_state": tuple(f"vehicle/{n}/state" for n in VEHICLES),
    "vehicle_setpoint": tuple(f"vehicle/{n}/setpoint" for n in VEHICLES),
    "link_health": tuple(f"link/{n}/health" for n in VEHICLES),
    "mission_phase": ("mission/phase",),
}
TRUTH_KEYS = ("truth/box", "truth/estimates", "truth/cables")  # periodic; truth/events as they happen


def prefix(mission_id: str) -> str:
    return f"{ROOT}/{mission_id}"


def generic(key: str) -> str:
    """'vehicle/3/state' -> 'vehicle/<n>/state' (the SCHEMA entry of a concrete key)."""
    return re.sub(r"^(vehicle|link)/[1-4]/", r"\1/<n>/", key)


def envelope(seq: int, t_s: float, wall_s: float, mission_id: str | None = None) -> dict:
    """The fields every payload starts with (``mission_id``: the publisher's, when it says)."""
    doc = {"schema": VERSION, "seq": seq, "t_s": num(t_s), "wall_s": wall_s}
    if mission_id is not None:
        doc["mission_id"] = mission_id
    return doc


def num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def vec(a) -> list:
    return [num(x) for x in a]


# -- payload bodies from a tick (the envelope is added by the publisher) ----------------------------
def box_state(r: TickRecord) -> dict:
    b, ref = r.box, r.reference
    ey, ez = float(b.p_W_m[0] - ref.p_W_m[0]), float(b.p_W_m[1] - ref.p_W_m[1])
    return {
        "t_mission_s": num(r.t_mission_s),
        "phase": r.phase,
        "p_W_m": vec(b.p_W_m),
        "theta_rad": num(b.theta_rad),
        "v_W_mps": vec(b.v_W_mps),
        "omega_radps": num(b.omega_radps),
        "pos_err_m": num(math.hypot(ey, ez)),
        "theta_err_rad": num(b.theta_rad - ref.theta_rad),
        "out_of_plane_m": num(r.box_out_of_plane_m),
    }


def box_reference(r: TickRecord) -> dict:
    ref = r.reference
    return {
        "t_mission_s": num(r.t_mission_s),
        "p_W_m": vec(ref.p_W_m),
        "v_W_mps": vec(ref.v_W_mps),
        "a_W_mps2": vec(ref.a_W_mps2),
        "theta_rad": num(ref.theta_rad),
        "omega_radps": num(ref.omega_radps),
        "alpha_radps2": num(ref.alpha_radps2),
    }


def wrench(r: TickRecord, law: str, bounds: dict | None = None) -> dict:
    """The request: a wrench in {B}, or the symmetric law's v (its bounds name beta1, beta2)."""
    if law == "adaptive" and not (bounds and "p1_B_m" in bounds):  # the Slotine-Li v, through A_v
        return {"law": law, "kind": "adaptive_v", "request": vec(r.request), "units": ["N", "N", "N"]}
    return {"law": law, "kind": "wrench_B", "request": vec(r.request), "units": ["N", "N", "N m"]}


def tensions(r: TickRecord) -> dict:
    a = r.allocation
    T = a.tensions.T_B_N
    sent = T * r.tension_scale
    angles = [num(x) for x in r.cable_angles_B_rad]
    margins = [num(min(x - c.min_rad, c.max_rad - x)) for x, c in zip(r.cable_angles_B_rad, r.cones)]
    return {
        "T_B_N": [vec(row) for row in sent],
        "magnitude_N": [num(math.hypot(*row)) for row in sent],
        "allocated_B_N": [vec(row) for row in T],
        "tension_scale": num(r.tension_scale),
        "status": a.status.value,
        "residual_N": num(a.residual_N),
        "active": list(a.active),
        "solve_time_s": num(a.solve_time_s),
        "cable_angles_B_rad": angles,
        "cones_B_rad": [[num(c.min_rad), num(c.max_rad)] for c in r.cones],
        "cone_margin_rad": margins,
        "inside_cones": all(m is not None and m >= 0.0 for m in margins),
    }


def estimates(r: TickRecord, law: str, bounds: dict | None) -> dict:
    """Physical estimates for both laws (and the symmetric law's beta1, beta2). ``bounds`` maps an
    estimate to [lo, hi], or a contact ("p1_B_m") to [[y_lo, y_hi], [z_lo, z_hi]]; ``at_bound`` names
    each estimate on its bound ("p1_B_m.y" for a contact coordinate)."""
    e = r.estimates
    if e is None:
        empty = ("mass_kg", "inertia_kgm2", "p1_B_m", "p2_B_m", "beta1_kgm", "beta2")
        return {"law": law, **dict.fromkeys(empty), "bounds": None, "at_bound": []}
    values = {"mass_kg": e.mass_kg, "inertia_kgm2": e.inertia_kgm2, "beta1_kgm": e.beta1_kgm, "beta2": e.beta2}
    at = []
    for k, b in (bounds or {}).items():
        if k in values:
            at += [k] if values[k] <= b[0] or values[k] >= b[1] else []
        elif k in ("p1_B_m", "p2_B_m"):
            p = getattr(e, k)
            at += [f"{k}.{axis}" for axis, v, (lo, hi) in zip("yz", p, b) if v <= lo or v >= hi]
    return {
        "law": law,
        **{k: num(v) for k, v in values.items()},
        "p1_B_m": vec(e.p1_B_m),
        "p2_B_m": vec(e.p2_B_m),
        "bounds": bounds,
        "at_bound": at,
    }


def vehicle_state(r: TickRecord, i: int) -> dict:
    v, tel = r.vehicles[i], r.telemetry[i]
    return {
        "n": i + 1,
        "sysid": tel.sysid,
        "p_W_m": vec(v.p_W_m),
        "v_W_mps": vec(v.v_W_mps),
        "phi_rad": num(v.phi_rad),
        "omega_radps": num(v.omega_radps),
        "mode": tel.mode,
        "armed": bool(tel.armed),
        "system_status": int(tel.system_status),
        "landed_state": int(tel.landed_state),
        "battery_V": None if tel.battery_V is None else num(tel.battery_V),
        "battery_pct": None if tel.battery_remaining_pct is None else num(tel.battery_remaining_pct),
        "sensors_healthy": tel.sensors_healthy,
        "out_of_plane_m": num(r.out_of_plane_m[i]) if i < len(r.out_of_plane_m) else None,
    }


def vehicle_setpoint(r: TickRecord, i: int) -> dict:
    sysid = r.telemetry[i].sysid
    if i >= len(r.setpoints):
        return {"n": i + 1, "sysid": sysid, "sent": False, "q_NED_FRD": None, "thrust_norm": None, "tilt_rad": None}
    sp = r.setpoints[i]
    return {
        "n": i + 1,
        "sysid": sysid,
        "sent": True,
        "q_NED_FRD": vec(sp.q_NED_FRD),
        "thrust_norm": num(sp.thrust_norm),
        "tilt_rad": num(q_ned_frd_to_planar_angle(sp.q_NED_FRD)),
    }


def link_health(r: TickRecord, i: int, heartbeat_timeout_s: float) -> dict:
    h = r.health[i]
    return {
        "n": i + 1,
        "sysid": r.telemetry[i].sysid,
        "alive": h.alive(heartbeat_timeout_s),
        "heartbeat_age_s": num(h.heartbeat_age_s),
        "telemetry_age_s": num(h.telemetry_age_s),
        "packet_loss": num(h.packet_loss) or 0.0,
        "received": int(h.received),
        "malformed": int(h.malformed),
        "duplicate_sysid": bool(h.duplicate_sysid),
    }


def mission_phase(phase: str, t_mission_s: float | None) -> dict:
    return {"phase": phase, "t_mission_s": None if t_mission_s is None else num(t_mission_s)}


def event(e: MissionEvent) -> dict:
    return {"kind": e.kind, "text": e.text, "vehicle": e.vehicle}


def bodies(r: TickRecord, group: str, law: str, bounds: dict | None, heartbeat_timeout_s: float):
    """(key, body) for every key of a rate group at this tick."""
    if group == "box_state":
        return [("box/state", box_state(r))]
    if group == "box_reference":
        return [("box/reference", box_reference(r))]
    if group == "wrench":
        return [("wrench", wrench(r, law, bounds))]
    if group == "tensions":
        return [("tensions", tensions(r))]
    if group == "estimates":
        return [("estimates", estimates(r, law, bounds))]
    if group == "mission_phase":
        return [("mission/phase", mission_phase(r.phase, r.t_mission_s))]
    n = len(r.telemetry)
    if group == "vehicle_state":
        return [(f"vehicle/{i + 1}/state", vehicle_state(r, i)) for i in range(n)]
    if group == "vehicle_setpoint":
        return [(f"vehicle/{i + 1}/setpoint", vehicle_setpoint(r, i)) for i in range(n)]
    if group == "link_health":
        return [(f"link/{i + 1}/health", link_health(r, i, heartbeat_timeout_s)) for i in range(n)]
    raise KeyError(group)


# -- validation -----------------------------------------------------------------------------------
def _ok(value, kind: str) -> bool:
    if kind.endswith("?"):
        if value is None:
            return True
        kind = kind[:-1]
    if kind == "num":
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "vec":  # a list of numbers (null where not finite)
        return isinstance(value, list) and all(x is None or _ok(x, "num") for x in value)
    return isinstance(value, {"str": str, "bool": bool, "list": list, "dict": dict}[kind])


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def validate(key: str, doc) -> list[str]:
    """Problems with a payload of ``key`` (relative, e.g. 'vehicle/2/state'); empty when valid."""
    spec = STATUS if key == "status" else {**ENVELOPE, **SCHEMA.get(generic(key), {})}
    if generic(key) not in SCHEMA and key != "status":
        return [f"{key}: not a documented key"]
    if not isinstance(doc, dict):
        return [f"{key}: payload is not a document"]
    problems = [f"{key}.{f}: missing" for f in spec if f not in doc]
    if key != "status":
        spec = {**spec, **ENVELOPE_OPTIONAL}
    problems += [
        f"{key}.{f}: expected {t}, got {_short(doc[f])}" for f, t in spec.items() if f in doc and not _ok(doc[f], t)
    ]
    if key != "status" and isinstance(doc.get("seq"), int) and doc["seq"] < 1:
        problems.append(f"{key}.seq: expected >= 1, got {doc['seq']}")
    if doc.get("schema") != VERSION:
        problems.append(f"{key}.schema: expected {VERSION}, got {doc.get('schema')!r}")
    return problems
