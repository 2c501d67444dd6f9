"""The in-process closed loop delays measurements and setpoints by the configured transport delay."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.build import build_controller, build_layer, cones_of, trajectory_of
from gcs.config import load_config
from sim_backend.experiments import initial_plant_state, plant_params_of
from sim_backend.full_sim import FullSimSettings, run_full
from sim_backend.plant import Plant

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("delay_s", [0.0, 0.010, 0.025])
def test_the_gcs_sees_the_plant_d_late_and_the_vehicles_get_its_setpoints_d_later(delay_s):
    cfg = load_config(ROOT / "configs/full_exp2.toml")
    params, run = plant_params_of(cfg), cfg.runs[0]
    controller = build_controller(cfg, run)
    layer = build_layer(cfg, run, controller)
    traj = trajectory_of(cfg)
    plant = Plant(params, initial_plant_state(cfg, params, layer, traj))

    seen = []  # (plant time at the tick, time stamp of the measurement the GCS used)
    update = layer.update_contacts  # given the measurement itself (the box law gets it moved by the lead)
    layer.update_contacts = lambda box, veh, dt, ref: (
        seen.append((plant.state.t_s, box.t_s)),
        update(box, veh, dt, ref),
    )[1]
    computed, applied = {}, []  # setpoint object -> tick time; (setpoint's tick time, time it reached the vehicle)
    setpoints = layer.setpoints

    def spy_setpoints(*args):
        out = setpoints(*args)
        computed[id(out[0][0])] = plant.state.t_s
        return out

    layer.setpoints = spy_setpoints
    set_setpoint = plant.set_setpoint

    def spy_set_setpoint(j, sp):
        if j == 0:
            applied.append((computed[id(sp)], plant.state.t_s))
        set_setpoint(j, sp)

    plant.set_setpoint = spy_set_setpoint
    run_full("delay", plant, controller, layer, traj, cones_of(cfg), FullSimSettings(0.2, 1000.0, 100.0, delay_s))

    assert len(seen) == 21
    for t_tick, t_measured in seen:
        # Before the first delayed measurement arrives, the GCS sees the initial state (t = 0).
        assert t_measured == pytest.approx(max(0.0, t_tick - delay_s), abs=1e-9)
    late = [t_applied - t_tick for t_tick, t_applied in applied if t_applied > 0.0]
    assert late and all(d == pytest.approx(delay_s, abs=1e-9) for d in late)
    assert applied[0] == (0.0, 0.0)  # the first setpoints hold from the start (streamed before t = 0)
