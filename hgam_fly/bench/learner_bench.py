"""Learner updates per second at the trainer's batch size, and where an update's time goes.

    result = run_learner_bench("maac", batch=128, updates=200)
    print(format_learner_bench(result))

One update is what :meth:`hgam_fly.learning.train.Trainer.learn` does: draw a batch from the PER
tree of role ``update % roles`` of a full :class:`~hgam_fly.learning.replay.PrioritizedReplay`
(``buffer`` transitions, the trainer's array layout, random contents with spread priorities),
gather it into tensors, run ``agent.update`` (every role's critic and actor step), write the new
priorities of every role's tree and soft-update the targets. ``WARMUP_UPDATES`` untimed updates
come first; torch runs on one intra-op thread, as in training.

On the set layout (``layout="set"``, the default: the team-size-agnostic learner
:class:`~hgam_fly.learning.graph_ddpg.GraphDdpg`) the learner reports its own phase boundaries
(``phase_hook``): ``target``, ``critic_forward``, ``actor_forward`` (the actors and the critic's
own-action pass), ``critic_backward``, ``actor_backward`` and ``steps`` (clipping and both
optimizers), between ``replay_sample``/``replay_gather`` and ``priority_update``/``soft_update``.

On the slots layout (:class:`~hgam_fly.learning.ddpg.MultiAgentDdpg`, MAAC), phases timed with
``time.perf_counter`` at their boundaries (fractions of the timed total):

- ``replay_sample``: stratified draw from the sum tree and importance weights;
- ``replay_gather``: fancy-indexing the flat arrays and wrapping them as tensors;
- ``target``: next actions and target Q, from the call of ``update`` to the first forward of an
  online critic;
- ``critic_forward`` / ``critic_backward`` / ``critic_step``: up to the first ``backward``, the
  ``backward``, then clipping and the optimizer step until an online actor is called again;
- ``actor_forward`` / ``actor_backward`` / ``actor_step``: the same for the actors (MAAC's
  temperature steps with its actor);
- ``priority_update``: |TD| to numpy and the sum-tree writes, every role;
- ``soft_update``: the target networks' Polyak step.

The boundaries inside ``update`` come from forward pre-hooks on the online critics and actors and
a wrapper around ``torch.Tensor.backward``, so the learners are timed unmodified; the hooks cost
microseconds against milliseconds per update.
"""

from __future__ import annotations

import contextlib
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

WARMUP_UPDATES = 10
FILL_BLOCK = 4096          # random transitions generated once and tiled to fill the buffer
BETA = 0.7                 # PER importance exponent used while timing (mid-way through its anneal)
PHASES = ("replay_sample", "replay_gather", "target", "critic_forward", "critic_backward", "critic_step",
          "actor_forward", "actor_backward", "actor_step", "priority_update", "soft_update")
_INSIDE_UPDATE = PHASES[2:9]
GRAPH_PHASES = ("replay_sample", "replay_gather", "target", "critic_forward", "actor_forward", "critic_backward",
                "actor_backward", "steps", "priority_update", "soft_update")


def run_learner_bench(algo: str = "hgam", batch: int = 256, updates: int = 200, profile: str = "paper-2m1c",
                      buffer: int = 100_000, seed: int = 0, layout: str = "set", device: str = "cpu") -> dict[str, Any]:
    """Time ``updates`` learner updates of ``algo`` at ``batch`` on a full replay of ``buffer``,
    the profile's observation in ``layout``, the learner on ``device``.

    Returns a dict with ``updates_per_s``, ``ms_per_update``, ``phase_s`` (seconds per phase,
    summed over the timed updates), ``phase_fraction`` (of the timed total), ``algo``, ``batch``,
    ``updates``, ``buffer``, ``profile``, ``team``, ``layout``, ``device``, ``torch_threads`` and
    ``parameters`` (trainable parameter count of actors and critics).
    """
    import torch

    from hgam_fly.errors import EnvUsageError
    from hgam_fly.learning.algos import make_learner
    from hgam_fly.learning.device import resolve_device
    from hgam_fly.learning.replay import PrioritizedReplay
    from hgam_fly.learning.train import _bundle_shapes
    from hgam_fly.profile import load_profile
    from hgam_fly.world.observation import learner_sizes

    if updates < 1 or batch < 1 or buffer < batch:
        raise EnvUsageError(f"the learner benchmark needs updates >= 1 and buffer >= batch >= 1; "
                            f"got updates={updates}, batch={batch}, buffer={buffer}.")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        prof = load_profile(profile).with_layout(layout)
        m, c = prof.team.muavs, prof.team.cuavs
        sizes = learner_sizes(prof)
        torch.manual_seed(seed)
        dev = resolve_device(device)
        agent = make_learner(algo, sizes, m, c, layout=layout).to(dev)
        n_roles = len(agent.roles)
        shapes = _bundle_shapes(SimpleNamespace(n_muav=m, n_cuav=c, n_uav=m + c, obs_sizes=sizes))
        replay = PrioritizedReplay(buffer, shapes, roles=n_roles, seed=seed)
        _fill(replay, shapes, buffer, np.random.default_rng(seed))
        clock = _GraphClock(agent) if hasattr(agent, "phase_hook") else _PhaseClock(agent)
        for _ in range(WARMUP_UPDATES):
            _one_update(agent, replay, batch, n_roles, clock, dev)
        flops = _update_flops(agent, replay, batch, n_roles, clock, dev)
        clock.reset()
        _sync(dev)
        start = time.perf_counter()
        with clock.instrumented():
            for _ in range(updates):
                _one_update(agent, replay, batch, n_roles, clock, dev)
        _sync(dev)
        elapsed = time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)
    total = sum(clock.phase_s.values())
    return {
        "algo": algo, "batch": batch, "updates": updates, "buffer": buffer, "profile": prof.name, "team": f"{m}m{c}c",
        "layout": layout, "device": str(dev),
        "updates_per_s": updates / elapsed, "ms_per_update": 1000.0 * elapsed / updates,
        "phase_s": dict(clock.phase_s), "phase_fraction": {k: v / total for k, v in clock.phase_s.items()},
        "torch_threads": 1,
        "parameters": {"actors": _count(agent.actors), "critics": _count(agent.critics)},
        "gflop_per_update": flops / 1e9, "gflop_per_s": flops / 1e9 * updates / elapsed,
    }


# One reference step's arithmetic, counted as FlopCounterMode counts the learner's (2 FLOP a
# multiply-add): forward and weight gradients of the three layers, input gradients of the last two
REFERENCE_GFLOP = 2 * 256 * (2 * (148 * 256 + 256 * 256 + 256 * 2) + (256 * 256 + 256 * 2)) / 1e9


def reference_steps_per_s(seconds: float = 3.0, seed: int = 0) -> float:
    """Steps per second of a fixed torch workload that normalises learner speed by machine speed:
    a 148-256-256-2 ReLU MLP, batch 256, forward, MSE backward and an Adam step, one intra-op
    thread (the workload of the project's ``shared/bench/torch_ref.py``)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        gen = torch.Generator().manual_seed(seed)
        net = torch.nn.Sequential(torch.nn.Linear(148, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256),
                                  torch.nn.ReLU(), torch.nn.Linear(256, 2))
        opt = torch.optim.Adam(net.parameters(), 1e-3)
        x, y = torch.randn(256, 148, generator=gen), torch.randn(256, 2, generator=gen)

        def step() -> None:
            opt.zero_grad()
            ((net(x) - y) ** 2).mean().backward()
            opt.step()

        for _ in range(50):
            step()
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            step()
            n += 1
        return n / (time.perf_counter() - t0)
    finally:
        torch.set_num_threads(threads)


def with_reference(run, seconds: float = 3.0) -> dict[str, Any]:
    """``run()``'s learner result with the reference workload timed just before and just after
    it, in the same process: ``reference_steps_per_s`` (their mean) and ``vs_reference``
    (updates per second over it)."""
    before = reference_steps_per_s(seconds)
    result = run()
    after = reference_steps_per_s(seconds)
    ref = 0.5 * (before + after)
    out = {**result, "reference_steps_per_s": ref, "reference_before_after": [before, after],
           "vs_reference": result["updates_per_s"] / ref}
    if result.get("gflop_per_update"):
        # the updates/s the learner would reach at the reference's own arithmetic rate, over the reference
        ref_gflop_s = REFERENCE_GFLOP * ref
        out["reference_gflop_per_s"] = ref_gflop_s
        out["vs_reference_at_reference_rate"] = ref_gflop_s / result["gflop_per_update"] / ref
    return out


def format_learner_bench(result: dict[str, Any]) -> str:
    """A header line and one aligned line per phase (ms per update, share of the time)."""
    head = (f"learner {result['algo']}, profile {result['profile']} ({result['team']}, {result['layout']} layout), "
            f"on {result['device']}, batch {result['batch']}, "
            f"{result['updates']} updates on a {result['buffer']:,}-transition replay, "
            f"{result['torch_threads']} torch thread: {result['updates_per_s']:,.1f} updates/s "
            f"({result['ms_per_update']:.2f} ms each; actors {result['parameters']['actors']:,} and critics "
            f"{result['parameters']['critics']:,} parameters)")
    width = max(len(p) for p in result["phase_s"])
    lines = [head]
    if "vs_reference" in result:
        lines.append(f"  reference workload {result['reference_steps_per_s']:,.1f} steps/s beside it: "
                     f"{result['vs_reference']:.3f} of the reference")
    if result.get("gflop_per_update"):
        line = (f"  arithmetic: {result['gflop_per_update']:.3f} GFLOP per update (torch's FlopCounterMode), "
                f"{result['gflop_per_s']:.1f} GFLOP/s")
        if "reference_gflop_per_s" in result:
            line += (f"; the reference runs {result['reference_gflop_per_s']:.1f} GFLOP/s, so at its rate the "
                     f"learner would reach {result['vs_reference_at_reference_rate']:.3f} of the reference")
        lines.append(line)
    for phase in result["phase_s"]:
        ms = 1000.0 * result["phase_s"][phase] / result["updates"]
        lines.append(f"  {phase:<{width}}  {ms:8.3f} ms  {100 * result['phase_fraction'][phase]:5.1f} %")
    return "\n".join(lines)


# --- internals ------------------------------------------------------------------------
def _update_flops(agent, replay, batch: int, n_roles: int, clock, dev) -> float:
    """FLOPs of one more (untimed) update, as torch's FlopCounterMode counts them (matrix products
    and the like; elementwise work is not counted)."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        _one_update(agent, replay, batch, n_roles, clock, dev)
    return float(counter.get_total_flops())


def _fill(replay, shapes: dict, n: int, rng: np.random.Generator) -> None:
    """Fill the replay with ``n`` plausible transitions and spread-out priorities on every tree."""
    block = min(FILL_BLOCK, n)
    data: dict[str, np.ndarray] = {}
    for key, (shape, dt) in shapes.items():
        if dt == np.bool_:
            p_true = 0.98 if key.endswith("alive") else 0.6
            data[key] = rng.random((block, *shape)) < p_true
        elif key == "act":
            data[key] = rng.uniform(-1, 1, (block, *shape)).astype(dt)
        elif key == "disc":
            ended = rng.random((block, 1)) < 0.05
            data[key] = np.broadcast_to(np.where(ended, 0.0, 0.98**3), (block, *shape)).astype(dt)
        else:
            data[key] = rng.standard_normal((block, *shape)).astype(dt)
    for at in range(0, n, block):
        k = min(block, n - at)
        replay.add({key: v[:k] for key, v in data.items()})
    for role in range(len(replay.trees)):
        replay.update_priorities(np.arange(n), rng.exponential(1.0, n), role)


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _one_update(agent, replay, batch: int, n_roles: int, clock, device) -> None:
    import torch

    from hgam_fly.learning.device import to_device

    role_tree = clock.count % n_roles
    t0 = time.perf_counter()
    idx, w = replay.sample(batch, role_tree, BETA)
    t1 = time.perf_counter()
    tensors = to_device(replay.gather(idx), device)
    weights = torch.from_numpy(w).to(device)
    t2 = time.perf_counter()
    clock.begin_update(t2)
    res = agent.update(tensors, weights)
    t3 = time.perf_counter()
    clock.end_update(t3)
    for role in agent.roles:
        name = "muav" if role == 0 else "cuav"
        replay.update_priorities(idx, res.pop(f"{name}_td_abs").cpu().numpy(), role)
    t4 = time.perf_counter()
    agent.soft_update()
    t5 = time.perf_counter()
    clock.add("replay_sample", t1 - t0)
    clock.add("replay_gather", t2 - t1)
    clock.add("priority_update", t4 - t3)
    clock.add("soft_update", t5 - t4)
    clock.count += 1


class _GraphClock:
    """Phases of :class:`~hgam_fly.learning.graph_ddpg.GraphDdpg` from its own ``phase_hook``."""

    def __init__(self, agent):
        self.agent = agent
        self.count = 0
        self.reset()

    def reset(self) -> None:
        self.phase_s = dict.fromkeys(GRAPH_PHASES, 0.0)
        self.last = 0.0

    def add(self, phase: str, seconds: float) -> None:
        self.phase_s[phase] += seconds

    def begin_update(self, t: float) -> None:
        self.last = t

    def end_update(self, t: float) -> None:
        pass

    def _mark(self, name: str) -> None:
        now = time.perf_counter()
        self.phase_s[name] += now - self.last
        self.last = now

    @contextlib.contextmanager
    def instrumented(self):
        self.agent.phase_hook = self._mark
        try:
            yield self
        finally:
            self.agent.phase_hook = None


class _PhaseClock:
    """Splits ``agent.update`` into phases from the order of its events: the first online-critic
    forward, the first backward (critics), the first online-actor call after it, the second
    backward (actors)."""

    def __init__(self, agent):
        self.agent = agent
        self.count = 0
        self.reset()

    def reset(self) -> None:
        self.phase_s = dict.fromkeys(PHASES, 0.0)
        self.marks: dict[str, float] = {}
        self.backwards = 0

    def add(self, phase: str, seconds: float) -> None:
        self.phase_s[phase] += seconds

    def begin_update(self, t: float) -> None:
        self.marks = {"start": t}
        self.backwards = 0

    def end_update(self, t: float) -> None:
        mk = self.marks
        order = ["start", "critic_fwd", "bwd1_start", "bwd1_end", "actor_fwd", "bwd2_start", "bwd2_end"]
        if not all(k in mk for k in order):
            return   # not instrumented (warm-up)
        times = [mk[k] for k in order] + [t]
        for phase, a, b in zip(_INSIDE_UPDATE, times[:-1], times[1:], strict=True):
            self.phase_s[phase] += b - a

    def _on_critic(self, *_args) -> None:
        self.marks.setdefault("critic_fwd", time.perf_counter())

    def _on_actor(self, *_args) -> None:
        if "bwd1_end" in self.marks:
            self.marks.setdefault("actor_fwd", time.perf_counter())

    @contextlib.contextmanager
    def instrumented(self):
        import torch

        handles = [mod.register_forward_pre_hook(self._on_critic) for mod in self.agent.critics]
        handles += [mod.register_forward_pre_hook(self._on_actor) for mod in self.agent.actors.modules()]
        original = torch.Tensor.backward
        clock = self

        def timed_backward(tensor, *args, **kwargs):
            clock.backwards += 1
            n = clock.backwards
            clock.marks.setdefault(f"bwd{n}_start", time.perf_counter())
            try:
                return original(tensor, *args, **kwargs)
            finally:
                clock.marks.setdefault(f"bwd{n}_end", time.perf_counter())

        torch.Tensor.backward = timed_backward
        try:
            yield self
        finally:
            torch.Tensor.backward = original
            for h in handles:
                h.remove()


def _count(modules) -> int:
    return sum(p.numel() for p in modules.parameters() if p.requires_grad)


__all__ = ["GRAPH_PHASES", "PHASES", "format_learner_bench", "run_learner_bench"]
