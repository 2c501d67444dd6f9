"""The mission step in-process (pure, a kinematic world): every failsafe and every verdict, each well under 1 s.

The configs are the shipped emulator mission with short phases at 50 Hz, so that a whole mission is a
few hundred ticks.
"""

from __future__ import annotations

import math

import pytest

from gcs.build import mission_core, verdict_settings
from gcs.config import load_config
from gcs.core.mission import Phase
from gcs.core.mission_io import CommandKind
from gcs.core.verdict import judge
from tests.conftest import MISSION_PHASES, ROOT
from tests.kinematic_world import KinematicWorld

SHORT = {
    "stream_s": 0.2,
    "slack_s": 0.4,
    "ramp_s": 0.4,
    "lift_s": 1.0,
    "transfer_s": 2.0,
    "track_s": 2.0,
    "return_s": 2.0,
    "set_down_s": 1.0,
    "release_s": 0.4,
}
GROUND = (0.0, 0.8, 0.0)


def config(**mission):
    cfg = load_config(ROOT / "configs/emulator.toml")
    return cfg.model_copy(
        update={
            "mission": cfg.mission.model_copy(update={**SHORT, **mission}),
            "gcs": cfg.gcs.model_copy(update={"control_rate_hz": 50.0}),
        }
    )


def world(cfg=None, **kw) -> KinematicWorld:
    return KinematicWorld(mission_core(cfg or config(), GROUND), **kw)


def phases(core) -> list[str]:
    return [name for name, _ in core.phases]


def verdict(w: KinematicWorld):
    core = w.core
    return judge(core.facts, core.phases, core.failsafes, verdict_settings(config()))


def test_the_mission_flies_every_phase_and_is_completed():
    w = world()
    core = w.run()
    assert phases(core) == MISSION_PHASES
    assert core.failsafes == []
    v = verdict(w)
    assert v.completed and v.cause is None, v.causes


def test_a_box_that_never_lifts_is_set_down_and_landed_and_not_completed():
    w = world(box_lifts=False)
    core = w.run()
    assert core.failsafes[0].startswith("box did not lift: too heavy or not held")
    names = phases(core)
    assert names[names.index("lift") + 1 :] == ["release", "land", "done"]
    assert "track" not in names
    v = verdict(w)
    assert not v.completed and v.cause.startswith("box never lifted")


def test_the_timeout_starts_the_team_descent_and_lands_everyone():
    w = world(config(timeout_s=4.0))
    core = w.run()
    assert core.failsafes == ["mission timeout (4 s): team descent"]
    names = phases(core)
    assert names[-4:] == ["descend", "release", "land", "done"]
    assert not any(w.armed)
    assert not verdict(w).completed


def test_thrust_saturated_for_too_long_starts_the_team_descent():
    cfg = config()
    cfg = cfg.model_copy(update={"limits": cfg.limits.model_copy(update={"thrust_max_norm": 0.51})})
    core = world(cfg).run()
    assert core.failsafes and core.failsafes[0].startswith("thrust saturated: vehicle"), core.failsafes
    assert "0.51 limit for 0.5 s" in core.failsafes[0]
    assert phases(core)[-1] == "done"


def test_a_stale_box_pose_stops_the_stream():
    w = world()
    w.run(until=lambda w: w.core.phase is Phase.TRACK)
    w.box_age_s = 1.0
    out = w.step()
    assert out.phase is Phase.FAILSAFE and all(sp is None for sp in out.setpoints)
    assert w.core.failsafes == ["stale box pose (1.00 s old); no more setpoints, PX4 takes over"]
    assert not verdict(w).completed


def test_a_mission_given_up_is_never_resumed_when_the_pose_comes_back():
    """PX4 returns to OFFBOARD by itself when setpoints resume after its failover: once the stream
    stopped, the GCS must send nothing more, even with a fresh pose and vehicles still in OFFBOARD."""
    w = world()
    w.run(until=lambda w: w.core.phase is Phase.TRACK)
    w.box_age_s = 1.0
    w.step()
    w.box_age_s = 0.0
    outs = [w.step() for _ in range(20)]
    assert all(sp is None for out in outs for sp in out.setpoints)
    assert all(out.commands == () for out in outs)
    w.modes = ["LAND"] * 4  # PX4's own failsafe took over: the mission ends
    assert w.step().done


def test_a_lost_link_descends_without_that_vehicle():
    w = world()
    w.run(until=lambda w: w.core.phase is Phase.TRACK)
    w.link_age_s[2] = math.inf
    core = w.run()
    assert core.failsafes[0].startswith("vehicle 3: link lost"), core.failsafes
    assert 2 in core.lost and phases(core)[-4:] == ["descend", "release", "land", "done"]
    assert all(out.setpoints[2] is None for out in w.outputs[-50:])


def test_a_vehicle_leaving_offboard_is_sent_land_and_the_team_descends():
    w = world()
    w.run(until=lambda w: w.core.phase is Phase.TRACK)
    w.modes[1] = "HOLD"
    out = w.step()
    assert w.core.failsafes == ["vehicle 2: left OFFBOARD (now HOLD); team descent without it"]
    assert [(c.kind, c.vehicles) for c in out.commands] == [(CommandKind.LAND, (1,))]
    assert out.phase is Phase.DESCEND


def test_first_abort_descends_second_lands_at_once():
    w = world()
    w.run(until=lambda w: w.core.phase is Phase.TRACK)
    w.aborts = 1
    assert w.step().phase is Phase.DESCEND
    w.aborts = 2
    out = w.step()
    assert out.phase is Phase.LAND and any(c.kind is CommandKind.LAND for c in out.commands)
    assert phases(w.run())[-3:] == ["descend", "land", "done"]


def test_the_pseudo_inverse_trips_the_cone_check_on_its_allocated_angles():
    cfg = config()
    cfg = cfg.model_copy(update={"runs": [cfg.runs[0].model_copy(update={"law": "pd", "allocator": "pinv"})]})
    core = world(cfg).run()
    assert core.failsafes[0].startswith("allocated cable"), core.failsafes
    assert "outside its cone" in core.failsafes[0]


def test_a_nan_vehicle_position_is_outside_every_limit():
    w = world()
    w.run(until=lambda w: w.core.phase is Phase.TRACK)
    w.nan_vehicle = 0
    core = w.run(until=lambda w: w.core.failsafes)
    assert core.failsafes, "a NaN position must trip a failsafe"


def test_preflight_refuses_a_box_too_heavy_for_the_thrust():
    cfg = config()
    cfg = cfg.model_copy(update={"model": cfg.model.model_copy(update={"mass_kg": 2.0})})
    problems = mission_core(cfg, GROUND).preflight_problems()
    assert len(problems) == 1 and problems[0].startswith("thrust margin: vehicle"), problems
    assert "box model mass 2.00 kg" in problems[0]


def test_preflight_refuses_a_track_below_the_rest_height():
    cfg = config()
    cfg = cfg.model_copy(update={"trajectory": cfg.trajectory.model_copy(update={"center_m": (0.0, 1.0)})})
    problems = mission_core(cfg, GROUND).preflight_problems()
    assert any(p.startswith("the planned box path dips to z") for p in problems), problems


@pytest.mark.parametrize("omega_radps, transfer_s", [(1.5, 5.0), (1.0, 8.0), (1.0, 10.0)])
def test_preflight_accepts_fast_circles_and_long_transfers(omega_radps, transfer_s):
    cfg = config(transfer_s=transfer_s)
    cfg = cfg.model_copy(update={"trajectory": cfg.trajectory.model_copy(update={"omega_radps": omega_radps})})
    assert mission_core(cfg, GROUND).preflight_problems() == []


@pytest.mark.parametrize("omega_radps", [1.0, 1.5])
def test_thrust_changes_smoothly_across_every_phase_switch_of_the_shipped_mission(omega_radps):
    """At the control rate, no vehicle's thrust may jump by more than 0.02 from one tick to the next,
    at a phase switch or inside a phase (a one-tick spike is a thrust cut or kick on real PX4). At
    1.5 rad/s the nominal allocation also changes its active set during the track."""
    cfg = load_config(ROOT / "configs/emulator.toml")
    cfg = cfg.model_copy(
        update={
            "mission": cfg.mission.model_copy(update={"track_s": 4.0}),
            "trajectory": cfg.trajectory.model_copy(update={"omega_radps": omega_radps}),
        }
    )
    w = KinematicWorld(mission_core(cfg, GROUND))
    w.run()
    flying = [o.record for o in w.outputs if o.record is not None and o.record.phase != "land"]
    worst_switch, worst_inside = 0.0, 0.0
    for a, b in zip(flying, flying[1:]):
        jump = max(abs(x.thrust_norm - y.thrust_norm) for x, y in zip(a.commanded, b.commanded))
        if a.phase != b.phase:
            worst_switch = max(worst_switch, jump)
        else:
            worst_inside = max(worst_inside, jump)
    assert worst_switch < 0.02 and worst_inside < 0.02, (worst_switch, worst_inside)


# -- out of the plane -------------------------------------------------------------------------------
def _tracking(w: KinematicWorld) -> bool:
    return w.core.phase is Phase.TRACK


def test_a_vehicle_out_of_the_plane_starts_the_team_descent():
    w = world()
    w.run(until=_tracking)
    assert not w.core.failsafes and w.core.north_ref_m == [0.3, 0.3, -0.3, -0.3]
    w.north_m[2] = -0.3 + 1.5  # vehicle 3, 1.5 m north of where it started
    core = w.run(until=lambda w: w.core.failsafes)
    assert core.failsafes[0].startswith("vehicle 3: 1.5 m out of the plane"), core.failsafes
    assert core.failsafes[0].endswith("team descent")
    assert core.descent is not None and core.phase is Phase.DESCEND
    assert 3 - 1 not in core.lost  # still commanded: it flies the descent, pitching back
    core = w.run()
    assert phases(core)[-1] == "done"


def test_the_box_out_of_the_plane_starts_the_team_descent():
    w = world()
    w.run(until=_tracking)
    w.box_north_m = -1.2
    core = w.run(until=lambda w: w.core.failsafes)
    assert core.failsafes[0].startswith("box: 1.2 m out of the plane"), core.failsafes
    assert core.phase is Phase.DESCEND


def test_within_the_limit_out_of_the_plane_is_logged_and_does_not_stop_the_mission():
    w = world(config(out_of_plane_m=2.0))
    w.run(until=_tracking)
    w.north_m[0] += 1.5
    out = w.step()
    assert out.record is not None and out.record.out_of_plane_m[0] == pytest.approx(1.5)
    assert out.record.out_of_plane_m[1:] == (0.0, 0.0, 0.0) and out.record.box_out_of_plane_m == 0.0
    assert not w.core.failsafes


def _pitch(sp) -> float:
    from gcs.core.frames import q_ned_frd_to_attitude

    return q_ned_frd_to_attitude(sp.q_NED_FRD)[1]


def test_the_pitch_setpoint_corrects_a_north_error_and_the_heading_is_held():
    import numpy as np

    w = world()
    w.yaw_rad = [0.4, 0.4, 0.4, 0.4]  # the heading they had on the ground, to be held
    w.run(until=_tracking)
    level = w.step().setpoints
    assert all(abs(_pitch(sp)) < 1e-12 for sp in level)  # on its north reference: no pitch
    w.north_m[0] += 0.2  # vehicle 1 north of its reference, vehicle 4 south of it
    w.north_m[3] -= 0.2
    sps = w.step().setpoints
    # Back south: thrust axis tilted south = nose up = positive pitch (FRD/NED); back north: negative.
    assert _pitch(sps[0]) > 0.05 and _pitch(sps[3]) < -0.05
    for sp, north_sign in ((sps[0], -1.0), (sps[3], 1.0)):
        w_, x, y, z = sp.q_NED_FRD
        R = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w_ * z), 2 * (x * z + w_ * y)],
                [2 * (x * y + w_ * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w_ * x)],
                [2 * (x * z - w_ * y), 2 * (y * z + w_ * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        thrust_ned = -R[:, 2]
        assert np.sign(thrust_ned[0]) == north_sign  # the thrust axis pulls it back to the plane
        assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(0.4)  # heading held
    # The in-plane tilts are those of the level case (the north force only adds to the vertical).
    from gcs.core.frames import q_ned_frd_to_attitude

    assert abs(q_ned_frd_to_attitude(sps[1].q_NED_FRD)[0] - q_ned_frd_to_attitude(level[1].q_NED_FRD)[0]) < 0.05
    assert w.core.north_ref_m == [0.3, 0.3, -0.3, -0.3] and w.core.yaw_ref_rad == [0.4] * 4


def test_a_non_finite_setpoint_stops_the_stream_as_a_failsafe():
    """A NaN vehicle state gives a NaN setpoint: nothing more is streamed (PX4's offboard-loss
    failsafe lands every vehicle), never a clipped tilt; the mission ends when PX4 has taken over."""
    w = world()
    w.run(until=lambda w: w.core.phase is Phase.TRACK)
    w.nan_vehicle = 0
    out = w.step()
    assert out.phase is Phase.FAILSAFE and all(sp is None for sp in out.setpoints)
    assert w.core.failsafes == ["non-finite setpoint for vehicle 1; no more setpoints, PX4 takes over"]
    assert all(sp is None for _ in range(10) for sp in w.step().setpoints)
    w.modes = ["LAND"] * 4
    assert w.step().done and not verdict(w).completed
