"""Telemetry payloads: every key builds a valid, JSON-encodable document; the docs list every field."""

import json
import math
import re

import pytest

from gcs.telemetry import schema
from gcs.telemetry.encoding import decode, encode
from tests.conftest import ROOT
from tests.telemetry_fixtures import BOUNDS, sample_record

DOC = (ROOT / "docs/telemetry.md").read_text()


def documents(record, law="adaptive", bounds=BOUNDS):
    for group in schema.GROUPS:
        for key, body in schema.bodies(record, group, law, bounds, 1.5):
            yield key, {"schema": schema.VERSION, "seq": 1, "t_s": record.t_s, "wall_s": 1.7e9, **body}


def test_every_key_of_a_tick_is_a_valid_json_document():
    keys = set()
    for key, doc in documents(sample_record()):
        assert schema.validate(key, doc) == [], key
        assert decode(encode(doc)) == doc
        keys.add(key)
    assert keys == {k for g in schema.GROUPS.values() for k in g}
    assert {schema.generic(k) for k in keys} | {
        "events",
        "truth/box",
        "truth/estimates",
        "truth/cables",
        "truth/events",
    } == set(schema.SCHEMA)


def test_non_finite_numbers_go_out_as_null_not_as_invalid_json():
    import dataclasses

    r = sample_record()
    r = dataclasses.replace(r, cable_angles_B_rad=(math.nan, r.cable_angles_B_rad[1]), tension_scale=math.inf)
    docs = dict(documents(r))
    t = docs["tensions"]
    assert t["cable_angles_B_rad"][0] is None and t["cone_margin_rad"][0] is None and t["tension_scale"] is None
    assert t["inside_cones"] is False
    json.loads(encode(t))  # strict JSON: no NaN tokens
    assert schema.validate("tensions", t) == ["tensions.tension_scale: expected num, got None"]


def test_a_tick_without_setpoints_and_a_pd_law_say_so():
    import dataclasses

    docs = dict(documents(dataclasses.replace(sample_record(), setpoints=(), estimates=None), law="pd", bounds=None))
    assert docs["vehicle/2/setpoint"]["sent"] is False and docs["vehicle/2/setpoint"]["thrust_norm"] is None
    assert docs["estimates"]["mass_kg"] is None and docs["estimates"]["law"] == "pd"
    assert docs["wrench"]["kind"] == "wrench_B" and docs["wrench"]["units"] == ["N", "N", "N m"]
    assert all(schema.validate(k, d) == [] for k, d in docs.items())


def test_estimates_at_their_bound_are_flagged():
    import dataclasses

    from gcs.core.types import Estimates

    docs = dict(
        documents(dataclasses.replace(sample_record(), estimates=Estimates(2.0, 0.1, (0.5, -0.8), (-0.5, -0.8))))
    )
    assert docs["estimates"]["at_bound"] == ["mass_kg"]


def test_validate_names_what_is_wrong():
    doc = dict(documents(sample_record()))["box/state"]
    assert schema.validate("box/state", {**doc, "schema": 2}) == ["box/state.schema: expected 1, got 2"]
    broken = {k: v for k, v in doc.items() if k != "pos_err_m"} | {"phase": 3}
    assert sorted(schema.validate("box/state", broken)) == [
        "box/state.phase: expected str, got 3",
        "box/state.pos_err_m: missing",
    ]
    assert schema.validate("box/unknown", doc) == ["box/unknown: not a documented key"]


def _section(key: str) -> str:
    m = re.search(rf"^### `{re.escape(key)}`.*?(?=^### |\Z)", DOC, re.S | re.M)
    if m:
        return m.group(0)
    rows = [line for line in DOC.splitlines() if line.startswith(f"| `{key}`")]
    assert rows, f"docs/telemetry.md has no section or table row for {key}"
    return rows[0]


@pytest.mark.parametrize("key", sorted(schema.SCHEMA) + ["status"])
def test_docs_describe_every_field(key):
    text = _section(key)
    fields = schema.STATUS if key == "status" else schema.SCHEMA[key]
    missing = [f for f in fields if f"`{f}`" not in text]
    assert missing == [], f"docs/telemetry.md, {key}: fields not described: {missing}"


def test_docs_describe_the_envelope_tokens_and_every_config_key():
    from gcs.config import TelemetryConfig, TelemetryRatesConfig

    for name in list(schema.ENVELOPE) + list(TelemetryConfig.model_fields) + list(TelemetryRatesConfig.model_fields):
        assert f"`{name}" in DOC, name
    for token in ("gcs", "link/<n>", "truth"):
        assert f"`{token}`" in DOC


def test_the_independent_laws_estimates_are_physical_with_contact_bounds():
    import dataclasses

    from gcs.config import load_config
    from gcs.core.types import Estimates
    from gcs.telemetry.publisher import mission_info

    cfg = load_config(ROOT / "configs/full_exp3.toml")
    cfg = cfg.model_copy(update={"adaptive": cfg.adaptive.model_copy(update={"contacts": "independent"})})
    bounds = mission_info(cfg, ROOT / "configs/full_exp3.toml", "m1").bounds
    assert bounds["p1_B_m"] == [[0.4, 0.6], [-0.85, -0.65]] and bounds["inertia_kgm2"] == [0.005, 5.0]
    est = Estimates(0.3, 0.12, (0.6, -0.7), (-0.45, -0.85))  # contact 1 at its y bound, contact 2 at its z bound
    docs = dict(documents(dataclasses.replace(sample_record(), estimates=est), bounds=bounds))
    e = docs["estimates"]
    assert (e["mass_kg"], e["inertia_kgm2"], e["p1_B_m"], e["p2_B_m"]) == (0.3, 0.12, [0.6, -0.7], [-0.45, -0.85])
    assert e["at_bound"] == ["p1_B_m.y", "p2_B_m.z"]
    assert docs["wrench"]["kind"] == "wrench_B" and docs["wrench"]["units"] == ["N", "N", "N m"]
    assert all(schema.validate(k, d) == [] for k, d in docs.items())
    symmetric = dict(documents(sample_record()))  # the fixture's symmetric-law bounds: v through A_v
    assert symmetric["wrench"]["kind"] == "adaptive_v" and symmetric["estimates"]["p2_B_m"] == [-0.5, -0.8]


def test_the_monitor_shows_each_contact_against_its_truth():
    import dataclasses

    from gcs.core.types import Estimates
    from gcs.telemetry.monitor_view import MissionView, render
    from sim_backend.emulator_truth import truth_bodies

    est = Estimates(0.3, 0.12, (0.6, -0.7), (-0.45, -0.85))
    view = MissionView("m1")
    doc = dict(documents(dataclasses.replace(sample_record(), estimates=est)))["estimates"]
    view.latest["estimates"] = doc
    snapshot = (1.0, [0.0] * 6, [1.0, 1.0], [1.0, 1.0], [140.0, 40.0], 0.3, 0.1, [(0.55, -0.7), (-0.45, -0.8)], [])
    truth = dict(truth_bodies(snapshot))["truth/estimates"]
    assert truth["p1_B_m"] == [0.55, -0.7] and truth["p2_B_m"] == [-0.45, -0.8]
    view.latest["truth/estimates"] = truth
    line = next(x for x in render(view, "tcp/127.0.0.1:1", width=160) if x.startswith("estim"))
    assert "J [kg m2] 0.120 (truth 0.100)" in line
    assert "p1 [m] [+0.600, -0.700] (truth [+0.550, -0.700])" in line and "p2 [m] [-0.450, -0.850]" in line
    narrow = render(view, "tcp/127.0.0.1:1", width=80)  # 80 columns: each contact on a line of its own
    assert any(x.strip() == "p1 [m] [+0.600, -0.700] (truth [+0.550, -0.700])" for x in narrow), narrow
