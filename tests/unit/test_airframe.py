"""Rotor geometry from a PX4 airframe file: the iris that PX4 SITL flies, and files that are wrong."""

import math

import pytest

from gcs.flight.px4_sitl import SitlError, resolve_sitl_dir
from sim_backend.airframe import parse_airframe, read_airframe

# The CA_ROTOR* lines of PX4's etc/init.d-posix/airframes/10016_none_iris (the shared SITL build).
IRIS = """#!/bin/sh
# @name Iris (no simulator)
. ${R}etc/init.d/rc.mc_defaults
param set-default CA_AIRFRAME 0
param set-default CA_ROTOR_COUNT 4
param set-default CA_ROTOR0_PX 0.1515
param set-default CA_ROTOR0_PY 0.245
param set-default CA_ROTOR0_KM 0.05
param set-default CA_ROTOR1_PX -0.1515
param set-default CA_ROTOR1_PY -0.1875
param set-default CA_ROTOR1_KM 0.05
param set-default CA_ROTOR2_PX 0.1515
param set-default CA_ROTOR2_PY -0.245
param set-default CA_ROTOR2_KM -0.05
param set-default CA_ROTOR3_PX -0.1515
param set-default CA_ROTOR3_PY 0.1875
param set-default CA_ROTOR3_KM -0.05
param set-default PWM_MAIN_FUNC1 101
"""


def shared_iris():
    try:
        return resolve_sitl_dir(None) / "etc/init.d-posix/airframes/10016_none_iris"
    except SitlError as exc:
        pytest.skip(str(exc))


def test_iris_rotors_with_px4_defaults_for_pz_and_ct():
    g = parse_airframe(IRIS)
    assert [r.p_FRD_m for r in g.rotors] == [
        (0.1515, 0.245, 0.0),
        (-0.1515, -0.1875, 0.0),
        (0.1515, -0.245, 0.0),
        (-0.1515, 0.1875, 0.0),
    ]
    assert [r.km_m for r in g.rotors] == [0.05, 0.05, -0.05, -0.05]
    assert [r.ct for r in g.rotors] == [6.5] * 4


def test_later_lines_override_and_comments_are_ignored():
    text = IRIS + "param set-default CA_ROTOR2_PZ -0.02  # below the arm\nparam set-default CA_ROTOR0_CT 5.0\n"
    g = parse_airframe(text)
    assert g.rotors[2].p_FRD_m == (0.1515, -0.245, -0.02)
    assert g.rotors[0].ct == 5.0


def test_the_px4_sitl_builds_iris_reads_as_the_copy_here():
    assert read_airframe(shared_iris()) == parse_airframe(IRIS)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda t: t.replace("param set-default CA_ROTOR_COUNT 4\n", ""), "CA_ROTOR_COUNT is not set"),
        (lambda t: t.replace("CA_ROTOR_COUNT 4", "CA_ROTOR_COUNT 2.5"), "CA_ROTOR_COUNT = '2.5' is not a count"),
        (lambda t: t.replace("CA_ROTOR_COUNT 4", "CA_ROTOR_COUNT 99"), "is not a count 1..8"),
        (lambda t: t.replace("CA_ROTOR_COUNT 4", "CA_ROTOR_COUNT 5"), "CA_ROTOR4_PX is not set"),
        (lambda t: t.replace("param set-default CA_ROTOR1_KM 0.05\n", ""), "CA_ROTOR1_KM is not set"),
        (lambda t: t.replace("CA_ROTOR3_PY 0.1875", "CA_ROTOR3_PY abc"), "CA_ROTOR3_PY = 'abc' is not a number"),
        (lambda t: t.replace("CA_ROTOR0_PX 0.1515", "CA_ROTOR0_PX nan"), "CA_ROTOR0_PX = 'nan' is not finite"),
        (lambda t: t.replace("CA_ROTOR0_PX 0.1515", "CA_ROTOR0_PX 1e6"), "farther than"),
        (lambda t: t.replace("CA_ROTOR2_KM -0.05", "CA_ROTOR2_KM 40"), "is not a moment ratio"),
        (lambda t: t + "param set-default CA_ROTOR1_CT 0\n", "CA_ROTOR1_CT = 0.0 must be > 0"),
    ],
)
def test_a_bad_airframe_is_one_clear_error_naming_the_parameter(change, message):
    with pytest.raises(ValueError, match=message):
        parse_airframe(change(IRIS), "iris")


def test_an_unreadable_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="cannot read the airframe"):
        read_airframe(tmp_path / "missing_airframe")
    binary = tmp_path / "garbage"
    binary.write_bytes(b"\xff\xfe\x00param set-default CA_ROTOR_COUNT\n")
    with pytest.raises(ValueError, match="CA_ROTOR_COUNT is not set"):
        read_airframe(binary)


def test_a_unit_torque_setpoint_is_what_px4s_allocator_makes_of_it_on_a_symmetric_x():
    # Arms a = 0.2 m on the diagonals, KM 0.05 alternating: PX4 normalizes roll and pitch so that a unit
    # torque sets each rotor +-1/sqrt(2) around hover (2 sqrt(2) a T_max), yaw so that it sets +-1 (4 KM T_max).
    from sim_backend.airframe import unit_torques_Nm

    a, km, t_max = 0.2, 0.05, 3.0
    lines = ["param set-default CA_ROTOR_COUNT 4"]
    for i, (px, py, k) in enumerate(((a, a, km), (-a, -a, km), (a, -a, -km), (-a, a, -km))):
        lines += [f"param set-default CA_ROTOR{i}_PX {px}", f"param set-default CA_ROTOR{i}_PY {py}"]
        lines += [f"param set-default CA_ROTOR{i}_KM {k}"]
    roll, pitch, yaw = unit_torques_Nm(parse_airframe("\n".join(lines)), t_max)
    assert roll == pytest.approx(2 * math.sqrt(2) * a * t_max) and pitch == pytest.approx(roll)
    assert yaw == pytest.approx(4 * km * t_max)
