"""Airframe and sim world files: the shipped values, and errors that name the file and the field."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from hgam_fly.dynamics.airframe import load_airframe, load_world_scale, shipped_airframes
from hgam_fly.errors import AirframeError, HgamFlyError
from hgam_fly.resources import resource_dir

SHIPPED = resource_dir("sim") / "airframes" / "sih-quad.yaml"


def test_sih_quad_holds_the_sih_body_and_px4_defaults():
    af = load_airframe("sih-quad")
    b = af.body
    assert (b.mass_kg, b.inertia_kg_m2, b.rotor_thrust_max_n, b.arm_length_m) == (1.0, (0.025, 0.025, 0.03), 5.0, 0.2)
    assert (b.linear_drag_n_per_m_s, b.motor_time_constant_s, af.simulation.physics_hz) == (1.0, 0.05, 250)
    ap = af.autopilot
    assert (ap.MPC_XY_VEL_MAX, ap.MPC_Z_VEL_MAX_UP, ap.MPC_Z_VEL_MAX_DN, ap.MPC_ACC_HOR) == (12.0, 3.0, 1.5, 3.0)
    assert (ap.MPC_TILTMAX_AIR, ap.MPC_THR_HOVER, ap.COM_OF_LOSS_T) == (45.0, 0.5, 1.0)
    assert (ap.MPC_XY_VEL_P_ACC, ap.MPC_XY_VEL_I_ACC, ap.MPC_XY_VEL_D_ACC) == (1.8, 0.4, 0.2)
    assert (ap.MPC_Z_VEL_P_ACC, ap.MPC_Z_VEL_I_ACC, ap.MPC_Z_VEL_D_ACC) == (4.0, 2.0, 0.0)
    assert af.thrust_max_n == 20.0 and af.weight_n == pytest.approx(9.80665)
    assert "sih-quad" in shipped_airframes()


def test_every_shipped_value_says_where_it_comes_from():
    # One source of truth, each number with its reason: every "key: value" line carries a comment.
    for line in SHIPPED.read_text().splitlines():
        if re.match(r"^\s+[A-Za-z_]+:\s*[-\d\[]", line):
            assert "#" in line, f"no source or reason for: {line.strip()}"


def _write(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load(SHIPPED.read_text())
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("edit, field, words", [
    (lambda d: d["autopilot"].update(MPC_FOO=1.0), "autopilot.MPC_FOO", "unknown field"),
    (lambda d: d["body"].update(mass_kg="heavy"), "body.mass_kg", "valid number"),
    (lambda d: d["autopilot"].update(MPC_TILTMAX_AIR=95.0), "autopilot.MPC_TILTMAX_AIR", "less than 90"),
    (lambda d: d["autopilot"].update(GF_ACTION=4), "autopilot.GF_ACTION", "should be 0, 1, 2, 3 or 5 (got 4)"),
    (lambda d: d["battery"].pop("capacity_ah"), "battery.capacity_ah", "missing"),
    (lambda d: d["body"].update(inertia_kg_m2=[0.025, 0.025]), "body.inertia_kg_m2.2", "missing"),
    (lambda d: d["simulation"].update(autopilot_hz=60), "simulation", "divide physics_hz"),
    (lambda d: d["autopilot"].update(BAT_CRIT_THR=0.3), "autopilot", "BAT_CRIT_THR"),
    (lambda d: d["body"].update(rotor_thrust_max_n=2.0), "<top level>", "cannot fly"),
])
def test_a_bad_airframe_file_names_the_file_and_the_field(tmp_path, edit, field, words):
    path = _write(tmp_path, edit)
    with pytest.raises(AirframeError) as err:
        load_airframe(path)
    text = str(err.value)
    assert str(path) in text and f"field '{field}" in text and words in text
    assert isinstance(err.value, HgamFlyError)


def test_unknown_names_and_broken_yaml_are_explained(tmp_path):
    with pytest.raises(AirframeError, match=r"No airframe named 'nope'\. Shipped: .*sih-quad"):
        load_airframe("nope")
    bad = tmp_path / "broken.yaml"
    bad.write_text("body: [unclosed\n")
    with pytest.raises(AirframeError, match="not valid YAML"):
        load_airframe(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(AirframeError, match="YAML mapping"):
        load_airframe(bad)


def test_paper_world_maps_units_and_steps_to_metres_and_seconds():
    scale = load_world_scale("paper")
    assert scale.speed_m_s(0.13) == pytest.approx(5.2)          # 0.13 units/step * 20 m / 0.5 s
    ned = scale.to_ned_m(np.array([[1.0, 2.0]]), np.array([1.5]))
    np.testing.assert_allclose(ned, [[40.0, 20.0, -30.0]])      # north = y, east = x, down = -alt
    xy, alt = scale.from_ned_m(ned)
    np.testing.assert_allclose(xy, [[1.0, 2.0]])
    np.testing.assert_allclose(alt, [1.5])
    np.testing.assert_allclose(scale.walls_ned_m((16.0, 16.0, 3.0)), [0, 320, 0, 320, -60, 0])
