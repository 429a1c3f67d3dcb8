"""Trajectory figures: the PNG's size, and what each panel draws for a trace worked out by hand."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from matplotlib.figure import Figure

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.errors import HgamFlyError
from hgam_fly.evaluation.plot import appeared, draw_trace, event_pois, panel_title, plot_traces
from hgam_fly.evaluation.trace import EpisodeTrace, TraceRecorder
from hgam_fly.profile import load_profile


def png_size(path) -> tuple[int, int]:
    """(width, height) in pixels from the PNG's IHDR chunk."""
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def hand_trace(**changes) -> EpisodeTrace:
    """A 2m1c episode of 4 steps in a 10 x 5 workspace.

    MUAV 1 is lost after step 2 (pos index 2); the CUAV charges MUAV 0 at steps 1 and 2;
    a cylinder (7, 2.5, 0.5) appeared mid-episode; PoI 2 appeared through an event, PoI 3 never.
    """
    pos = np.array([
        [[1.0, 1.0], [1.0, 2.0], [0.5, 1.5]],
        [[2.0, 1.0], [2.0, 2.0], [1.5, 1.5]],
        [[3.0, 1.0], [3.0, 2.5], [2.5, 1.2]],
        [[4.0, 1.0], [3.0, 2.5], [3.5, 1.2]],
        [[5.0, 1.5], [3.0, 2.5], [4.5, 1.4]],
    ])
    fields = dict(
        policy="hand", profile="not-a-shipped-profile", seed=42, pos=pos, roles=("muav", "muav", "cuav"),
        charge_target=np.array([[-1], [0], [0], [-1]]), charge_stored=np.array([[0.0], [2.0], [1.5], [0.0]]),
        poi_pos=np.array([[2.0, 1.0], [4.0, 4.0], [8.0, 4.0], [9.0, 1.0]]),
        poi_data0=np.array([1.0, 0.8, 0.5, 0.6]), poi_data=np.array([0.0, 0.8, 0.25, 0.6]),
        poi_on=np.array([True, True, True, False]),
        cylinders=np.array([[2.0, 4.0, 0.6], [7.0, 2.5, 0.5]]), boxes=np.array([[8.5, 1.0, 0.5, 0.4]]),
        cylinders_t0=np.array([[2.0, 4.0, 0.6]]), boxes_t0=np.array([[8.5, 1.0, 0.5, 0.4]]),
        size=(10.0, 5.0), lost=np.array([-1, 2, -1]),
        metrics={"C": 0.5625, "omega": 0.75, "upsilon": 0.1, "D": 0.5, "F": 0.5}, cause="time limit",
    )
    fields.update(changes)
    trace = EpisodeTrace(**fields)
    trace.poi_appear = np.array([0, 0, 2, 9])
    return trace


def test_hand_trace_panel_draws_lost_uav_event_obstacle_and_charging():
    trace = hand_trace()
    ax = Figure().add_subplot()
    drawn = draw_trace(ax, trace)
    # the lost MUAV's path stops where it was lost and ends in an x there, not an end dot
    paths = [np.asarray(line.get_xydata()) for line in drawn["paths"]]
    assert [len(p) for p in paths] == [5, 3, 5]
    assert len(drawn["lost"]) == 1 and len(drawn["ends"]) == 2 and len(drawn["starts"]) == 3
    np.testing.assert_allclose(drawn["lost"][0].get_offsets(), [[3.0, 2.5]])
    assert drawn["paths"][2].get_linestyle() != "-"  # CUAV dashed
    assert drawn["paths"][0].get_linestyle() == "-"
    # one of the two cylinders appeared: hatched; the box was there from the start
    assert len(drawn["new_obstacles"]) == 1 and len(drawn["obstacles"]) == 2
    assert drawn["new_obstacles"][0].get_hatch() == "////"
    np.testing.assert_allclose(drawn["new_obstacles"][0].center, [7.0, 2.5])
    # charging at steps 1 and 2: CUAV at pos[2] and pos[3], linked to MUAV 0 at the same moments
    np.testing.assert_allclose(drawn["charging"][0].get_offsets(), [[2.5, 1.2], [3.5, 1.2]])
    np.testing.assert_allclose(drawn["charged"][0].get_segments(),
                               [[[2.5, 1.2], [3.0, 1.0]], [[3.5, 1.2], [4.0, 1.0]]])
    # PoIs 0, 1 from the start (PoI 3 never appeared), PoI 2 from the event; shade by data left:
    # PoI 0 emptied (light), PoI 1 untouched (dark)
    np.testing.assert_allclose(drawn["pois"][0].get_offsets(), [[2.0, 1.0], [4.0, 4.0]])
    np.testing.assert_allclose(drawn["event_pois"][0].get_offsets(), [[8.0, 4.0]])
    light, dark = drawn["pois"][0].get_facecolors()[:, :3].sum(1)
    assert light > dark
    assert ax.get_title() == ("hand · seed 42 · ended: time limit at step 4\n"
                              "C 0.562   ω 0.750   υ 0.100   D 0.500   F 0.500")


def test_hand_trace_png_size(tmp_path):
    # 1 panel 4.8 in wide; map 4.0 x 2.0 in + header 0.6 + footer 1.2 = 3.8 in; 120 dpi
    out = plot_traces([hand_trace()], tmp_path / "hand.png")
    assert out == tmp_path / "hand.png" and out.stat().st_size > 0
    assert png_size(out) == (576, 456)
    # 2 panels and a title: 9.6 in x (3.8 + 0.35) in
    out = plot_traces([hand_trace(), hand_trace(policy="other")], tmp_path / "sub" / "two.png", title="two")
    assert png_size(out) == (1152, 498)


def test_obstacle_and_poi_helpers():
    assert appeared(np.array([[1.0, 1.0, 0.5], [2.0, 2.0, 0.5]]), np.array([[2.0, 2.0, 0.5]])).tolist() == [
        True, False]
    assert appeared(np.zeros((2, 4)), np.zeros((0, 4))).tolist() == [True, True]
    # a trace without poi_appear falls back to poi_on_t0
    trace = hand_trace()
    del trace.poi_appear
    trace.poi_on_t0 = np.array([True, False, False, False])
    assert event_pois(trace).tolist() == [False, True, True, False]
    # ... and without either, to its profile: unknown here, so none are marked
    del trace.poi_on_t0
    assert not event_pois(trace).any()
    # missing metrics print as a dash
    assert panel_title(hand_trace(metrics={"C": 0.5}, cause="")).endswith("ω –   υ –   D –   F –")


def test_plot_needs_a_trace(tmp_path):
    with pytest.raises(HgamFlyError, match="at least one EpisodeTrace"):
        plot_traces([], tmp_path / "none.png")


def test_plot_traces_from_batched_env(tmp_path):
    profile = load_profile("paper-2m1c-dynamic")
    traces = []
    for seed in (3, 4):
        env = BatchedEnv(profile, num_envs=1, seed=seed, auto_reset=False)
        env.reset()
        recorder = TraceRecorder(env)
        rng = np.random.default_rng(seed)
        heading = rng.uniform(-1, 1, (1, env.n_uav, 2))
        for _ in range(30):
            # mostly keep heading, so paths are lines rather than knots
            heading = np.clip(heading + rng.normal(0, 0.3, heading.shape), -1, 1)
            recorder.record(env.step(heading))
            if recorder.done:
                break
        traces.append(recorder.finish(policy=f"random-{seed}"))
    out = plot_traces(traces, tmp_path / "env.png", title="paper-2m1c-dynamic")
    w, h = png_size(out)
    # 2 panels of a 16 x 16 workspace: 9.6 in x (4.0 + 0.6 + 1.2 + 0.35) in
    assert w / h == pytest.approx(9.6 / 6.15, rel=0.01)
    assert (w, h) == (1152, 738)
