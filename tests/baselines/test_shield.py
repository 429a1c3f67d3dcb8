"""The action shield's flight stages (brake, battery hold) against hand-worked cases and the
property the brake must always keep."""

import json

import numpy as np
import pytest

from hgam_fly.baselines.shield import BRAKE_BACK_OFF, BRAKE_MARGIN, HOLD_BELOW, Shield
from hgam_fly.profile import load_profile
from hgam_fly.resources import resource_dir

VIEW = 4.0
BRAKE = {"radius": 0.2, "step_length": 0.13, "hover_below_norm": 0.05, "full_step_norm": 0.5, "margin": 0.08}


def _brake_only() -> Shield:
    """Steering that never turns (safe 1e-6 units) in front of the brake: the brake alone."""
    return Shield(16, VIEW, 1e-6, brake=BRAKE)


def _obs(ranges: dict[int, float], energy: float = 1.0) -> np.ndarray:
    """One MUAV observation: 16 laser ranges (beam k at 2 pi k / 16) over the view range, free
    unless given, then the remaining energy at index 16."""
    obs = np.ones(17)
    for beam, r in ranges.items():
        obs[beam] = r / VIEW
    obs[16] = energy
    return obs


@pytest.mark.parametrize("wall, action, expected", [
    # a full step (0.13) ends 0.35 - 0.13 = 0.22 from the wall, inside 0.2 + 0.08; half of it
    # (0.065) ends at 0.285: flown, with the norm of a half step, 0.05 + 0.5 * 0.45 = 0.275
    (0.35, (1.0, 0.0), (0.275, 0.0)),
    # 0.30 - 0.13, - 0.065 and - 0.0325 all end inside 0.28: hover
    (0.30, (1.0, 0.0), (0.0, 0.0)),
    # 0.5 - 0.13 = 0.37 keeps clear: the action is flown as it is
    (0.50, (1.0, 0.0), (1.0, 0.0)),
    # a half step (norm 0.275, 0.065 units) at 0.30: its half ends at 0.2675, its quarter
    # (0.01625) at 0.28375: flown with norm 0.05 + 0.125 * 0.45 = 0.10625
    (0.30, (0.275, 0.0), (0.10625, 0.0)),
    # a hover stays a hover
    (0.21, (0.01, 0.0), (0.01, 0.0)),
])
def test_the_brake_shortens_a_step_towards_a_wall_by_hand(wall, action, expected):
    out = _brake_only()(_obs({0: wall}), np.array(action), role="muav")
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_the_brake_lets_a_uav_fly_away_from_what_is_close_behind_it():
    # the surface 0.25 behind (beam 8, -x): after a full step +x it is 0.38 away
    out = _brake_only()(_obs({8: 0.25}), np.array([1.0, 0.0]))
    np.testing.assert_allclose(out, [1.0, 0.0])


def _backing_off() -> Shield:
    return Shield(16, VIEW, 1e-6, brake={**BRAKE, "back_off": True})


@pytest.mark.parametrize("hits, action, expected", [
    # a hover 0.21 from a wall ahead (+x) is inside 0.2 + 0.08: a full step straight back (-x)
    # ends 0.34 from it, farther than any other step (a full step at 22.5 degrees off it: 0.334),
    # so it is flown at the full-step norm 0.5
    ({0: 0.21}, (0.01, 0.0), (-0.5, 0.0)),
    # 0.25 from the wall every step towards it ends inside 0.28 and the hover is inside too: back
    ({0: 0.25}, (1.0, 0.0), (-0.5, 0.0)),
    # braked to a hover 0.30 from the wall: the hover point keeps 0.28, so it stays a hover
    ({0: 0.30}, (1.0, 0.0), (0.0, 0.0)),
    # a corner, 0.22 from a wall ahead (+x) and one to the left (+y): straight back ends 0.2555
    # from the left one; the diagonal out, a full step along 225 degrees, ends
    # hypot(0.22 + 0.0919, 0.0919) = 0.3252 from both: flown with norm 0.5, (-0.3536, -0.3536)
    ({0: 0.22, 4: 0.22}, (0.0, 0.0), (-0.5 / 2**0.5, -0.5 / 2**0.5)),
    # between two walls 0.25 away on either side: a full step along them ends hypot(0.25, 0.13)
    # = 0.2818 from both, the farthest; the first of the two ways (-y) is flown
    ({0: 0.25, 8: 0.25}, (0.0, 0.0), (0.0, -0.5)),
    # a wall 0.26 ahead and one 0.45 behind: straight back ends 0.32 from the one behind, the
    # diagonal hypot(0.45 - 0.0919, 0.0919) = 0.3697 and hypot(0.26 + 0.0919, 0.0919) = 0.3637
    ({0: 0.26, 8: 0.45}, (0.0, 0.0), (-0.5 / 2**0.5, -0.5 / 2**0.5)),
    # boxed in, 0.2 from four walls: every step ends closer to one of them than the hover point
    ({0: 0.2, 4: 0.2, 8: 0.2, 12: 0.2}, (0.0, 0.0), (0.0, 0.0)),
])
def test_back_off_moves_a_hover_out_of_the_margin_by_hand(hits, action, expected):
    out = _backing_off()(_obs(hits), np.array(action), role="muav")
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_back_off_changes_nothing_but_hovers_inside_the_margin():
    rng = np.random.default_rng(11)
    k = 4000
    ranges = np.where(rng.random((k, 16)) < 0.3, rng.uniform(0.1, 1.0, (k, 16)), VIEW)
    obs = np.concatenate([ranges / VIEW, np.ones((k, 1))], axis=1)
    act = np.where(rng.random((k, 1)) < 0.3, 0.0, rng.uniform(-1.0, 1.0, (k, 2)))
    plain, backed = _brake_only()(obs, act), _backing_off()(obs, act)
    hits = ranges[..., None] * _brake_only().dirs                              # (K, N, 2)
    seen = ranges < VIEW
    norm = np.linalg.norm(plain, axis=1)
    hovers = np.clip((norm - 0.05) / 0.45, 0.0, 1.0) == 0.0
    inside = hovers & (_clearance(hits, seen, np.zeros((k, 2))) <= 0.28)
    changed = np.any(backed != plain, axis=1)
    assert inside.sum() > 100 and changed.sum() > 50              # both outcomes occur in the sample
    assert not np.any(changed & ~inside)                          # only hovers inside the margin change
    n_b = np.linalg.norm(backed[changed], axis=1)
    frac = np.clip((n_b - 0.05) / 0.45, 0.0, 1.0)
    move = backed[changed] / n_b[:, None] * (frac * 0.13)[:, None]
    before = _clearance(hits[changed], seen[changed], np.zeros((changed.sum(), 2)))
    after = _clearance(hits[changed], seen[changed], move)
    assert np.all(after > before)                                 # every step out ends farther off
    # a hover inside the margin stays one only when no step along a beam direction (whole, 1/2,
    # 1/4) would end farther from every hit point
    stuck = inside & ~changed
    assert stuck.sum() > 0
    here = _clearance(hits[stuck], seen[stuck], np.zeros((stuck.sum(), 2)))
    dirs = _brake_only().dirs
    for d in dirs:
        for scale in (1.0, 0.5, 0.25):
            move = np.broadcast_to(d * scale * 0.13, (stuck.sum(), 2))
            assert np.all(_clearance(hits[stuck], seen[stuck], move) <= here + 1e-12)


def _clearance(hits, seen, move):
    """The distance (K,) from each row's end of ``move`` (K, 2) to its closest seen hit point."""
    gap = np.linalg.norm(hits - move[:, None, :], axis=-1)
    return np.where(seen, gap, np.inf).min(axis=1)


def test_the_battery_hold_stops_a_low_muav_and_nothing_else():
    shield = Shield(16, VIEW, 1e-6, battery_hold={"below": 0.05, "energy_at": 16})
    act = np.array([0.6, 0.8])
    np.testing.assert_allclose(shield(_obs({}, energy=0.04), act, role="muav"), [0.0, 0.0])
    np.testing.assert_allclose(shield(_obs({}, energy=0.06), act, role="muav"), act)
    np.testing.assert_allclose(shield(_obs({}, energy=0.04), act, role="cuav"), act)   # CUAVs have no such field


def test_whatever_the_brake_flies_keeps_every_seen_surface_clear():
    rng = np.random.default_rng(7)
    shield = _brake_only()
    dirs = shield.dirs
    k = 4000
    ranges = np.where(rng.random((k, 16)) < 0.3, rng.uniform(0.1, 1.0, (k, 16)), VIEW)
    obs = np.concatenate([ranges / VIEW, np.ones((k, 1))], axis=1)
    act = rng.uniform(-1.0, 1.0, (k, 2))
    out = shield(obs, act)
    norm_in, norm_out = np.linalg.norm(act, axis=1), np.linalg.norm(out, axis=1)
    frac = np.clip((norm_out - 0.05) / 0.45, 0.0, 1.0)
    move = out / np.maximum(norm_out, 1e-12)[:, None] * (frac * 0.13)[:, None]
    gap = _clearance(ranges[..., None] * dirs, ranges < VIEW, move)
    flew = frac > 0
    assert flew.sum() > k // 3 and (~flew).sum() > 0       # both outcomes occur in the sample
    assert np.all(gap[flew] > 0.2 + 0.08)
    assert np.all(norm_out <= np.maximum(norm_in, 0.0) + 1e-12)              # never a longer step
    # the direction is the (steered) actor's own
    both = flew & (norm_in > 1e-9)
    cos = (out[both] * act[both]).sum(1) / (norm_out[both] * norm_in[both])
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_stages_travel_in_the_manifest_and_old_manifests_fly_without_them():
    prof = load_profile("paper-2m1c")
    flight = Shield.from_profile(prof, flight=True)
    back = Shield.from_dict(json.loads(json.dumps(flight.to_dict())))
    assert back.brake == flight.brake and back.hold == flight.hold and back.back_off == flight.back_off
    assert back.brake["margin"] == BRAKE_MARGIN and back.hold == (HOLD_BELOW, 21) and flight.back_off is BRAKE_BACK_OFF
    trained = Shield.from_profile(prof)
    assert trained.brake is None and trained.hold is None
    assert Shield.from_dict(trained.to_dict()).brake is None


@pytest.mark.parametrize("name, back_off", [
    *[(name, False) for name in ("paper-2m1c-hgam", "paper-2m1c-hgam-s0", "paper-2m1c-hgam-s1", "paper-2m1c-hgam-s2")],
    ("generalist-hgam", True),
])
def test_the_shipped_hgam_policies_fly_with_brake_and_hold(name, back_off):
    manifest = json.loads((resource_dir("policies") / name / "manifest.json").read_text())
    shield = Shield.from_dict(manifest["action"]["shield"])
    assert shield.brake is not None and shield.hold is not None
    assert shield.back_off is back_off
    energy = next(f for f in manifest["observation"]["muav"]["fields"] if f["name"] == "energy")
    assert shield.hold[1] == energy["start"]


def test_the_cli_offers_the_shields_stage_sets():
    from hgam_fly.baselines.shield import STAGES
    from hgam_fly.cli.train import SHIELD_STAGES

    assert SHIELD_STAGES == STAGES


def test_a_manifest_stage_missing_a_field_is_refused_by_name():
    from hgam_fly.errors import PolicyError

    d = Shield.from_profile(load_profile("paper-2m1c"), flight=True).to_dict()
    del d["brake"]["margin"]
    with pytest.raises(PolicyError, match=r"action\.shield\.brake .* lacks margin"):
        Shield.from_dict(d)
