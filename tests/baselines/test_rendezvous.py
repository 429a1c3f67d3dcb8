"""The shield's team-link rendezvous against hand-worked cases: who flies where while the link is
silent, and that nothing changes while it is live."""

import json

import numpy as np
import pytest

from hgam_fly.baselines.shield import RENDEZVOUS, Shield, heading_to
from hgam_fly.errors import PolicyError
from hgam_fly.profile import load_profile
from hgam_fly.resources import resource_dir

RAMP = {"step_length": 0.13, "hover_below_norm": 0.05, "full_step_norm": 0.5}
STAGE = {**RAMP, "return_below": 0.3, "charge_to": 0.95, "near": 1.0, "stop": 0.8, "energy_at": 16}


def _rendezvous_only() -> Shield:
    """Steering that never turns (safe 1e-6 units) behind the rendezvous: the stage alone."""
    return Shield(16, 4.0, 1e-6, rendezvous=STAGE)


def _obs(energy: float) -> np.ndarray:
    """One observation with every laser free and the remaining energy (over battery_max) at 16."""
    obs = np.ones(17)
    obs[16] = energy
    return obs


@pytest.mark.parametrize("offset, stop, expected", [
    ((1.0, 0.0), 0.8, (0.5, 0.0)),          # 0.2 to go: more than a step, the full step's norm 0.5
    # 0.05 to go: 0.05 / 0.13 of a step, norm 0.05 + 0.3846 * 0.45 = 0.22308
    ((0.85, 0.0), 0.8, (0.05 + 0.05 / 0.13 * 0.45, 0.0)),
    ((0.0, -0.5), 0.8, (0.0, 0.0)),         # already closer than stop: hover
    ((0.0, 0.0), 0.0, (0.0, 0.0)),          # there: hover
    ((0.0, -3.0), 0.0, (0.0, -0.5)),
])
def test_heading_to_flies_whole_steps_then_the_step_that_ends_at_the_stop(offset, stop, expected):
    np.testing.assert_allclose(heading_to(np.array(offset), stop, **{
        "step": 0.13, "hover": 0.05, "full": 0.5}), expected, atol=1e-12)


@pytest.mark.parametrize("role, energy, link, expected", [
    ("muav", 0.2, (0.0, 5.0, 0.0), (-0.3, 0.7)),     # the link is live: the actor flies
    ("cuav", 1.0, (1.0, 0.0, -2.0), (0.0, -0.5)),    # a CUAV keeps station: back where it was
    ("cuav", 1.0, (1.0, 0.0, 0.0), (0.0, 0.0)),      # ...and hovers there
    ("muav", 0.5, (1.0, 5.0, 0.0), (-0.3, 0.7)),     # silent, but enough battery and far: the actor flies
    ("muav", 0.2, (1.0, 5.0, 0.0), (0.5, 0.0)),      # below 0.3: to the CUAV's last-known position
    ("muav", 0.9, (1.0, 0.6, 0.0), (0.0, 0.0)),      # within 1.0 and below 0.95: stays to be charged
    # within 1.0 but 0.1 beyond the stop: flies the 0.1 in, norm 0.05 + 0.1 / 0.13 * 0.45
    ("muav", 0.5, (1.0, 0.9, 0.0), (0.05 + 0.1 / 0.13 * 0.45, 0.0)),
    ("muav", 0.96, (1.0, 0.6, 0.0), (-0.3, 0.7)),    # charged: the actor flies again
    ("muav", 0.2, (0.0, 0.0, 0.0), (-0.3, 0.7)),     # no rendezvous point: the actor flies
])
def test_who_flies_where_while_the_link_is_silent(role, energy, link, expected):
    out = _rendezvous_only()(_obs(energy)[None], np.array([[-0.3, 0.7]]), role, link=np.array([link]))
    np.testing.assert_allclose(out, [expected], atol=1e-12)


def test_without_a_link_or_the_stage_nothing_changes():
    act = np.array([[-0.3, 0.7]])
    np.testing.assert_allclose(_rendezvous_only()(_obs(0.1)[None], act, "muav"), act, atol=1e-12)
    silent = np.array([[1.0, 5.0, 0.0]])
    np.testing.assert_allclose(Shield(16, 4.0, 1e-6)(_obs(0.1)[None], act, "muav", link=silent), act, atol=1e-12)


def test_rows_act_independently_in_a_batch():
    obs = np.stack([_obs(0.2), _obs(0.5), _obs(0.2)])
    link = np.array([[1.0, 0.0, 3.0], [1.0, 0.0, 3.0], [0.0, 0.0, 3.0]])
    out = _rendezvous_only()(obs, np.tile([-0.3, 0.7], (3, 1)), "muav", link=link)
    np.testing.assert_allclose(out, [[0.0, 0.5], [-0.3, 0.7], [-0.3, 0.7]], atol=1e-12)


def test_the_flight_stages_carry_the_rendezvous_through_the_manifest():
    flight = Shield.from_profile(load_profile("paper-2m1c"), flight=True)
    # within the CUAV's charging radius (1.5) of the point, hovering 0.4 inside it
    assert flight.rendezvous == {**RAMP, **RENDEZVOUS, "near": 1.5, "stop": 1.1, "energy_at": 21}
    back = Shield.from_dict(json.loads(json.dumps(flight.to_dict())))
    assert back.rendezvous == flight.rendezvous
    assert Shield.from_profile(load_profile("paper-2m1c")).rendezvous is None
    d = flight.to_dict()
    del d["rendezvous"]["charge_to"]
    with pytest.raises(PolicyError, match=r"action\.shield\.rendezvous .* lacks charge_to"):
        Shield.from_dict(d)


def test_the_generalist_flies_with_the_rendezvous_and_the_specialists_without():
    def stage(name):
        manifest = json.loads((resource_dir("policies") / name / "manifest.json").read_text())
        return Shield.from_dict(manifest["action"]["shield"]).rendezvous

    assert stage("generalist-hgam") == Shield.from_profile(load_profile("paper-2m1c"), flight=True).rendezvous
    assert stage("paper-2m1c-hgam-s0") is None
