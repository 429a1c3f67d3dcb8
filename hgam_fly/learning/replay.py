"""Experience replay: N-step transitions and prioritized sampling (paper §5.2).

- :class:`NStepAssembler` turns the env's per-step results into N-step transitions
  ``(o_t, a_t, R_t = sum_k gamma^k r_{t+k}, o_{t+h}, gamma^h or 0)`` with ``h = N`` or fewer when
  the episode ends first; ``gamma`` may differ per UAV (one discount per role), so ``R`` and the
  discount are per UAV (B, U). A terminated episode does not bootstrap; a truncated one (step limit)
  bootstraps from its last observation.
- :class:`SumTree` is a vectorized sum tree: priority updates and stratified sampling of a
  whole batch cost one numpy pass per tree level.
- :class:`PrioritizedReplay` stores transitions in flat arrays (capacity ``C``) and keeps one sum
  tree per critic (role), as the paper keeps a PER tree per UAV type; sampling is proportional
  to ``priority^alpha`` and comes with importance weights ``(N P(i))^-beta`` over their largest possible value.

Observation bundles are tuples of arrays in this order: ``OBS_KEYS``.
"""

from __future__ import annotations

import numpy as np

OBS_KEYS = ("muav", "cuav", "graph", "graph_mask", "alive")


def obs_bundle(obs) -> tuple[np.ndarray, ...]:
    """An env Observation as a tuple of arrays in ``OBS_KEYS`` order."""
    return tuple(getattr(obs, k) for k in OBS_KEYS)


class SumTree:
    """A binary sum tree over ``capacity`` leaves (rounded up to a power of two)."""

    def __init__(self, capacity: int):
        size = 1
        while size < capacity:
            size *= 2
        self.size = size
        self.depth = int(np.log2(size))
        self.tree = np.zeros(2 * size, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    def update(self, idx: np.ndarray, priority: np.ndarray) -> None:
        """Set leaves ``idx`` (K,) to ``priority`` (K,), then fix their ancestors."""
        node = np.asarray(idx, dtype=np.int64) + self.size
        self.tree[node] = priority
        for _ in range(self.depth):
            node = np.unique(node // 2)
            self.tree[node] = self.tree[2 * node] + self.tree[2 * node + 1]

    def find(self, mass: np.ndarray) -> np.ndarray:
        """Leaf index holding each cumulative ``mass`` (K,) in [0, total)."""
        node = np.ones(len(mass), dtype=np.int64)
        mass = np.array(mass, dtype=np.float64)
        for _ in range(self.depth):
            left = 2 * node
            go_right = mass >= self.tree[left]
            mass = np.where(go_right, mass - self.tree[left], mass)
            node = left + go_right
        return node - self.size

    def leaves(self, idx: np.ndarray) -> np.ndarray:
        return self.tree[np.asarray(idx) + self.size]


class PrioritizedReplay:
    """Flat transition storage with one prioritized sum tree per role."""

    def __init__(self, capacity: int, shapes: dict[str, tuple[tuple[int, ...], np.dtype]],
                 roles: int = 2, alpha: float = 0.6, eps: float = 1e-3, seed: int = 0):
        self.capacity = int(capacity)
        self.alpha = float(alpha)
        self.eps = float(eps)
        self.data = {k: np.zeros((self.capacity, *shape), dtype=dt) for k, (shape, dt) in shapes.items()}
        self.trees = [SumTree(self.capacity) for _ in range(roles)]
        self.max_priority = [1.0] * roles
        self.cursor = 0
        self.count = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.count

    def add(self, batch: dict[str, np.ndarray]) -> None:
        """Append K transitions (every array's first axis is K); new ones get the max priority."""
        k = len(next(iter(batch.values())))
        idx = (self.cursor + np.arange(k)) % self.capacity
        for key, arr in batch.items():
            self.data[key][idx] = arr
        for r, tree in enumerate(self.trees):
            tree.update(idx, np.full(k, self.max_priority[r] ** self.alpha))
        self.cursor = int((self.cursor + k) % self.capacity)
        self.count = min(self.count + k, self.capacity)

    def sample(self, batch_size: int, role: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        """Indices (K,) drawn proportionally to priority^alpha (stratified), and IS weights (K,)."""
        tree = self.trees[role]
        total = tree.total
        edges = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        idx = np.minimum(tree.find(np.minimum(edges, np.nextafter(total, 0))), self.count - 1)
        prob = tree.leaves(idx) / total
        weights = (self.count * np.maximum(prob, 1e-12)) ** (-beta)
        # Normalised by the largest weight any stored transition could get (the rarest one), so
        # a batch's weights do not depend on which others it happened to draw.
        p_min = tree.leaves(np.arange(self.count)).min() / total
        w_max = (self.count * max(p_min, 1e-12)) ** (-beta)
        return idx, (weights / w_max).astype(np.float32)

    def update_priorities(self, idx: np.ndarray, td_error: np.ndarray, role: int) -> None:
        priority = np.abs(td_error) + self.eps
        self.max_priority[role] = max(self.max_priority[role], float(priority.max()))
        self.trees[role].update(idx, priority**self.alpha)

    def gather(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        return {k: v[idx] for k, v in self.data.items()}


class NStepAssembler:
    """Builds N-step transitions from a batched env's steps, one env at a time in effect."""

    def __init__(self, n: int, gamma: float | np.ndarray):
        """``gamma``: one discount, or one per UAV (U,)."""
        self.n = int(n)
        self.gamma = np.asarray(gamma, dtype=np.float64)
        self.ring: list[dict] = []   # oldest first, at most n entries

    def push(self, obs, act, reward, terminated, truncated, next_obs, label=None) -> list[dict]:
        """Take one env step; returns transitions now complete (a list of dicts of arrays).

        obs / next_obs: bundles (tuples in OBS_KEYS order) of arrays (B, ...); next_obs is the
        observation after the step (the ended episode's last one where an episode ended).
        act (B, U, 2), reward (B, U), terminated / truncated (B,); label (B, U, 2) a teacher's
        action at ``obs`` (the executed action when None), carried with the transition. Each
        transition's ``ret`` and ``disc`` are (B', U).
        """
        done = terminated | truncated
        self.ring.append({"obs": obs, "act": act, "rew": reward, "done": done,
                          "label": act if label is None else label})
        out: list[dict] = []
        b = len(done)
        if len(self.ring) > self.n:
            self.ring.pop(0)
        # Entry i of the ring (0 oldest) started at step t - (len - 1 - i). It is emitted now if
        # no later step before the newest ended its episode, and either it has reached N steps
        # or the newest step ends its episode.
        length = len(self.ring)
        # Walk from the oldest entry forward, tracking whether its episode already ended.
        for i in range(length):
            later = np.zeros(b, dtype=bool)
            for j in range(i, length - 1):
                later |= self.ring[j]["done"]
            horizon = length - i
            full = horizon == self.n
            emit = ~later & (done | full)
            if not emit.any():
                continue
            ret = np.zeros_like(reward, dtype=np.float64)
            for k in range(horizon):
                ret += (self.gamma**k) * self.ring[i + k]["rew"]
            disc = np.where(terminated[:, None], 0.0, np.broadcast_to(self.gamma**horizon, reward.shape))
            sel = np.flatnonzero(emit)
            entry = self.ring[i]
            out.append({
                "obs": tuple(a[sel] for a in entry["obs"]),
                "act": entry["act"][sel],
                "label": entry["label"][sel],
                "ret": ret[sel].astype(np.float32),
                "next_obs": tuple(a[sel] for a in next_obs),
                "disc": disc[sel].astype(np.float32),
            })
        return out
