"""Replay: N-step targets by hand, prioritized sampling frequencies, importance weights."""

from __future__ import annotations

import numpy as np
import pytest

from hgam_fly.learning.replay import NStepAssembler, PrioritizedReplay, SumTree


def _obs(value: float, b: int = 1):
    return (np.full((b, 1), value, np.float32),)


def _push(asm, t, rew, term=False, trunc=False, b=1):
    return asm.push(_obs(t, b), np.zeros((b, 1, 2), np.float32), np.full((b, 1), rew),
                    np.array([term] * b), np.array([trunc] * b), _obs(t + 1, b))


def test_nstep_returns_and_bootstrap_by_hand():
    g = 0.5
    asm = NStepAssembler(3, g)
    assert _push(asm, 0, 1.0) == []
    assert _push(asm, 1, 2.0) == []
    out = _push(asm, 2, 4.0)
    # R_0 = 1 + 0.5*2 + 0.25*4 = 3, bootstrap from o_3 with gamma^3 = 0.125
    assert len(out) == 1
    assert out[0]["ret"][0, 0] == pytest.approx(3.0)
    assert out[0]["disc"][0, 0] == pytest.approx(0.125)
    assert out[0]["obs"][0][0, 0] == 0 and out[0]["next_obs"][0][0, 0] == 3
    out = _push(asm, 3, 8.0)
    assert out[0]["ret"][0, 0] == pytest.approx(2 + 0.5 * 4 + 0.25 * 8)   # R_1 = 6


def test_nstep_flushes_on_termination_without_bootstrap():
    asm = NStepAssembler(3, 0.5)
    _push(asm, 0, 1.0)
    out = _push(asm, 1, 2.0, term=True)
    # both pending steps end with the episode: R_0 = 1 + 0.5*2 = 2, R_1 = 2; no bootstrap
    rets = sorted(float(o["ret"][0, 0]) for o in out)
    assert rets == [2.0, 2.0]
    assert all(float(o["disc"][0, 0]) == 0.0 for o in out)
    # the next episode starts clean: nothing from before leaks into it
    assert _push(asm, 10, 1.0) == [] and _push(asm, 11, 1.0) == []
    out = _push(asm, 12, 1.0)
    assert len(out) == 1 and float(out[0]["obs"][0][0, 0]) == 10


def test_nstep_truncation_bootstraps_with_the_shorter_horizon():
    asm = NStepAssembler(3, 0.5)
    _push(asm, 0, 1.0)
    out = _push(asm, 1, 1.0, trunc=True)
    by_start = {float(o["obs"][0][0, 0]): o for o in out}
    assert float(by_start[0.0]["disc"][0, 0]) == pytest.approx(0.25)   # two steps
    assert float(by_start[1.0]["disc"][0, 0]) == pytest.approx(0.5)    # one step


def test_sum_tree_total_and_find():
    tree = SumTree(5)
    tree.update(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    assert tree.total == pytest.approx(10.0)
    assert tree.find(np.array([0.0, 0.99, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99])).tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    tree.update(np.array([1]), np.array([0.0]))
    assert tree.total == pytest.approx(8.0)


def test_prioritized_sampling_is_proportional_to_priority_power_alpha():
    alpha = 0.6
    buf = PrioritizedReplay(8, {"x": ((), np.float32)}, roles=1, alpha=alpha, seed=0)
    buf.add({"x": np.arange(4, dtype=np.float32)})
    td = np.array([1.0, 2.0, 4.0, 8.0])
    buf.update_priorities(np.arange(4), td - buf.eps, role=0)   # priority = td exactly
    expected = td**alpha / (td**alpha).sum()
    counts = np.zeros(4)
    n = 0
    for _ in range(400):
        idx, _ = buf.sample(64, role=0, beta=0.4)
        counts += np.bincount(idx, minlength=4)
        n += 64
    freq = counts / n
    # 25 600 draws: the standard error of each frequency is below 0.003
    assert np.allclose(freq, expected, atol=0.015)


def test_importance_weights_by_hand():
    buf = PrioritizedReplay(4, {"x": ((), np.float32)}, roles=1, alpha=1.0, eps=0.0, seed=0)
    buf.add({"x": np.zeros(2, np.float32)})
    buf.update_priorities(np.array([0, 1]), np.array([1.0, 3.0]), role=0)
    idx, w = buf.sample(2, role=0, beta=1.0)
    # P = (1/4, 3/4), N = 2: w = (N P)^-1 = (2, 2/3), normalised by the max -> (1, 1/3)
    expect = {0: 1.0, 1: 1.0 / 3.0}
    for i, wi in zip(idx, w, strict=True):
        assert wi == pytest.approx(expect[int(i)], rel=1e-5)


def test_nstep_carries_the_label_of_the_transitions_first_step():
    asm = NStepAssembler(2, 0.5)
    for t in range(3):
        out = asm.push(_obs(t), np.full((1, 1, 2), t, np.float32), np.ones((1, 1)), np.array([False]),
                       np.array([False]), _obs(t + 1), label=np.full((1, 1, 2), 10 + t, np.float32))
    # the transition emitted at t = 2 starts at t = 1: its action is 1 and its label 11
    assert out[0]["act"][0, 0, 0] == 1 and out[0]["label"][0, 0, 0] == 11
    # without a label the executed action stands in for it
    plain = NStepAssembler(1, 0.5)
    out = plain.push(_obs(0), np.full((1, 1, 2), 3.0, np.float32), np.ones((1, 1)), np.array([False]),
                     np.array([False]), _obs(1))
    assert out[0]["label"][0, 0, 0] == 3.0


def test_each_uav_discounts_with_its_own_gamma():
    asm = NStepAssembler(2, np.array([0.5, 0.9]))     # a MUAV at 0.5, a CUAV at 0.9
    act = np.zeros((1, 2, 2), np.float32)
    no = np.array([False])
    asm.push(_obs(0), act, np.array([[1.0, 1.0]]), no, no, _obs(1))
    out = asm.push(_obs(1), act, np.array([[2.0, 2.0]]), no, no, _obs(2))
    # R_0 = 1 + g * 2 per UAV; bootstrap gamma^2 per UAV
    np.testing.assert_allclose(out[0]["ret"][0], [1 + 0.5 * 2, 1 + 0.9 * 2], rtol=1e-6)
    np.testing.assert_allclose(out[0]["disc"][0], [0.25, 0.81], rtol=1e-6)
    end = asm.push(_obs(2), act, np.array([[4.0, 4.0]]), np.array([True]), no, _obs(3))
    assert all(np.all(t["disc"] == 0.0) for t in end)   # a termination bootstraps for nobody
