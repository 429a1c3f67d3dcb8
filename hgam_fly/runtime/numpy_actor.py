"""The exported actors' forward pass in numpy, for one decision at a time.

A flying agent decides for one UAV every step; for a batch of one the TorchScript interpreter
costs more than the arithmetic (~120 µs a call, ~0.5 ms after the agent's idle wait has cooled
the caches). These functions run the same layers on the same weights (read from the TorchScript
file's ``state_dict``) with a few small matrix products:

- HGAM actor (:class:`hgam_fly.learning.networks.HgamActor`): per-type encoders plus type
  embeddings, one dense attention over (self, closest MUAV, closest CUAV) with the absent ones
  masked, an MLP head, tanh;
- MADDPG actor (``MlpActor``): an MLP with tanh;
- MAAC actor (``GaussianActor``): the trunk and the mean, tanh (the deterministic action);
- set actor (:class:`hgam_fly.learning.set_networks.SetActor`, the set layout): its own encoder,
  each present node through the node encoder plus its type embedding, attention over itself and
  the present nodes (or their mean, or none), the head, tanh; any number of node slots.

:func:`numpy_actor` recognises the architecture from the weight names and checks itself against
the TorchScript module on random inputs; it returns None (use torch) when it does not know the
architecture or the check fails. :func:`write_numpy_actor` stores the weights with those inputs
and the TorchScript outputs in an ``.npz`` beside the ``.pt`` (``hgam-fly export`` does), and
:func:`load_numpy_actor` reads them back and checks itself against the recorded outputs without
importing torch: the agent's start-up then skips torch's ~2 s import. Inputs and outputs as the
TorchScript actor: obs (K, D), nbr (K, 2, Dn), mask (K, 2) bool -> (K, 2).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numba import njit

from hgam_fly.compiling import inner_kernel

PARITY_TOLERANCE = 1e-5     # headings in [-1, 1]: a numpy forward's largest error against float64
MAX_TOLERANCE = 1e-4        # ... however much torch's own float32 result rounds


def _leaky(x: np.ndarray, slope: float) -> np.ndarray:
    return np.where(x > 0, x, slope * x)


def _mlp(w: dict[str, np.ndarray], prefix: str, indices: tuple[int, ...], x: np.ndarray) -> np.ndarray:
    """Linear layers ``prefix.i`` for i in ``indices`` with LeakyReLU(0.01) between them."""
    for n, i in enumerate(indices):
        x = x @ w[f"{prefix}.{i}.weight"].T + w[f"{prefix}.{i}.bias"]
        if n < len(indices) - 1:
            x = _leaky(x, 0.01)
    return x


@inner_kernel
def _dense(x, weight, bias, slope, out):
    """out = x @ weight.T + bias, then LeakyReLU(slope) unless slope is 1 (x (D,), out (H,));
    summed in float64, so the float32 result is as close to torch's as torch's rounding allows."""
    for j in range(weight.shape[0]):
        acc = np.float64(bias[j])
        for i in range(weight.shape[1]):
            acc += np.float64(weight[j, i]) * np.float64(x[i])
        out[j] = acc if (acc > 0 or slope == 1.0) else slope * acc


@njit(cache=True)
def _hgam_one(obs, nbr, mask, w, role, out):
    """HGAM actor for one UAV: obs (D,), nbr (2, Dn), mask (2,) -> out (2,). ``w``: the weights in
    the order of :data:`_HGAM_KEYS`."""
    (s0w, s0b, s2w, s2b, m0w, m0b, m2w, m2b, c0w, c0b, c2w, c2b, emb, gw, a_src, a_dst,
     h0w, h0b, h2w, h2b) = w
    hid = s0w.shape[0]
    tmp = np.empty(hid, np.float32)
    nodes = np.empty((3, hid), np.float32)
    _dense(obs, s0w, s0b, 0.01, tmp)
    _dense(tmp, s2w, s2b, 1.0, nodes[0])
    _dense(nbr[0], m0w, m0b, 0.01, tmp)
    _dense(tmp, m2w, m2b, 1.0, nodes[1])
    _dense(nbr[1], c0w, c0b, 0.01, tmp)
    _dense(tmp, c2w, c2b, 1.0, nodes[2])
    for j in range(hid):
        nodes[0, j] += emb[role, j]
        nodes[1, j] += emb[0, j]
        nodes[2, j] += emb[1, j]
    wh = np.empty((3, hid), np.float32)
    zero = np.zeros(hid, np.float32)
    for n in range(3):
        _dense(nodes[n], gw, zero, 1.0, wh[n])
    dst = np.float32(0.0)
    for j in range(hid):
        dst += wh[0, j] * a_dst[j]
    e = np.empty(3, np.float32)
    top = -np.inf
    for n in range(3):
        if n == 0 or mask[n - 1]:
            src = np.float32(0.0)
            for j in range(hid):
                src += wh[n, j] * a_src[j]
            v = dst + src
            e[n] = v if v > 0 else np.float32(0.2) * v
            top = max(top, e[n])
    total = np.float32(0.0)
    for n in range(3):
        if n == 0 or mask[n - 1]:
            e[n] = np.exp(e[n] - top)
            total += e[n]
        else:
            e[n] = 0.0
    cat = np.empty(2 * hid, np.float32)
    for j in range(hid):
        cat[j] = nodes[0, j]
        g = np.float32(0.0)
        for n in range(3):
            g += e[n] / total * wh[n, j]
        cat[hid + j] = g
    _dense(cat, h0w, h0b, 0.01, tmp)
    _dense(tmp, h2w, h2b, 1.0, out)
    for j in range(2):
        out[j] = np.tanh(out[j])


_HGAM_KEYS = ("self_enc.0.weight", "self_enc.0.bias", "self_enc.2.weight", "self_enc.2.bias",
              "muav_enc.0.weight", "muav_enc.0.bias", "muav_enc.2.weight", "muav_enc.2.bias",
              "cuav_enc.0.weight", "cuav_enc.0.bias", "cuav_enc.2.weight", "cuav_enc.2.bias",
              "type_emb", "gat.w.weight", "gat.a_src", "gat.a_dst",
              "head.0.weight", "head.0.bias", "head.2.weight", "head.2.bias")


def _hgam_numba(w: dict[str, np.ndarray], role: int) -> Callable:
    return _row_by_row(_hgam_one, tuple(np.ascontiguousarray(w[k]) for k in _HGAM_KEYS), role)


def _row_by_row(kernel, weights: tuple, *args) -> Callable:
    """A batch forward from a one-UAV numba ``kernel(obs, nbr, mask, weights, *args, out)``."""
    out = np.empty(2, np.float32)

    def forward(obs: np.ndarray, nbr: np.ndarray, mask: np.ndarray) -> np.ndarray:
        res = np.empty((len(obs), 2), np.float32)
        for k in range(len(obs)):
            kernel(np.ascontiguousarray(obs[k], np.float32), np.ascontiguousarray(nbr[k], np.float32),
                   np.ascontiguousarray(mask[k]), weights, *args, out)
            res[k] = out
        return res
    return forward


def _hgam(w: dict[str, np.ndarray], role: int) -> Callable:
    def forward(obs: np.ndarray, nbr: np.ndarray, mask: np.ndarray) -> np.ndarray:
        emb = w["type_emb"]
        h_self = _mlp(w, "self_enc", (0, 2), obs) + emb[role]
        h_m = _mlp(w, "muav_enc", (0, 2), nbr[:, 0]) + emb[0]
        h_c = _mlp(w, "cuav_enc", (0, 2), nbr[:, 1]) + emb[1]
        nodes = np.stack([h_self, h_m, h_c], axis=1)                        # (K, 3, H)
        wh = nodes @ w["gat.w.weight"].T
        src = wh @ w["gat.a_src"]                                           # (K, 3)
        dst = wh[:, 0] @ w["gat.a_dst"]                                     # (K,)
        e = _leaky(dst[:, None] + src, 0.2)
        adj = np.concatenate([np.ones((len(mask), 1), bool), mask], axis=1)
        e = np.where(adj, e, -np.inf)
        alpha = np.exp(e - e.max(axis=1, keepdims=True))
        alpha /= alpha.sum(axis=1, keepdims=True)
        g = np.einsum("kn,knh->kh", alpha, wh)
        return np.tanh(_mlp(w, "head", (0, 2), np.concatenate([h_self, g], axis=1)))
    return forward


@njit(cache=True)
def _set_one(obs, nodes, mask, w, role, kind, out):
    """Set actor (:class:`hgam_fly.learning.set_networks.SetActor`) for one UAV: obs (D,), nodes
    (S, Dn), mask (S,) -> out (2,); ``kind`` 0 attention, 1 mean, 3 none. ``w``: the weights in
    the order of :data:`_SET_KEYS`."""
    (s0w, s0b, s2w, s2b, n0w, n0b, n2w, n2b, emb, gw, a_src, a_dst, h0w, h0b, h2w, h2b) = w
    hid = s0w.shape[0]
    tmp = np.empty(hid, np.float32)
    h_self = np.empty(hid, np.float32)
    _dense(obs, s0w, s0b, 0.01, tmp)
    _dense(tmp, s2w, s2b, 1.0, h_self)
    for j in range(hid):
        h_self[j] += emb[role, j]
    g = np.zeros(hid, np.float32)
    if kind != 3:
        n_slots = nodes.shape[0]
        zero = np.zeros(hid, np.float32)
        wh_self = np.empty(hid, np.float32)
        _dense(h_self, gw, zero, 1.0, wh_self)
        wh = np.zeros((n_slots, hid), np.float32)
        hv = np.empty(hid, np.float32)
        count = 0
        for s in range(n_slots):
            if not mask[s]:
                continue
            count += 1
            _dense(nodes[s], n0w, n0b, 0.01, tmp)
            _dense(tmp, n2w, n2b, 1.0, hv)
            for j in range(hid):
                hv[j] += nodes[s, 8] * emb[0, j] + nodes[s, 9] * emb[1, j]
            _dense(hv, gw, zero, 1.0, wh[s])
        if kind == 1:
            if count > 0:
                for s in range(n_slots):
                    if mask[s]:
                        for j in range(hid):
                            g[j] += wh[s, j]
                for j in range(hid):
                    g[j] /= count
        else:
            # the scores, softmax and weighted sum in float64, as _dense sums: float32 sums over
            # the hidden width drift from the float64 outputs by more than torch's own rounding
            dst = 0.0
            src = 0.0
            for j in range(hid):
                dst += np.float64(wh_self[j]) * np.float64(a_dst[j])
                src += np.float64(wh_self[j]) * np.float64(a_src[j])
            e_self = dst + src
            e_self = e_self if e_self > 0 else 0.2 * e_self
            e = np.full(n_slots, -np.inf, np.float64)
            top = e_self
            for s in range(n_slots):
                if mask[s]:
                    v = dst
                    for j in range(hid):
                        v += np.float64(wh[s, j]) * np.float64(a_src[j])
                    e[s] = v if v > 0 else 0.2 * v
                    top = max(top, e[s])
            a_self = np.exp(e_self - top)
            total = a_self
            for s in range(n_slots):
                if mask[s]:
                    e[s] = np.exp(e[s] - top)
                    total += e[s]
                else:
                    e[s] = 0.0
            for j in range(hid):
                acc = a_self / total * np.float64(wh_self[j])
                for s in range(n_slots):
                    acc += e[s] / total * np.float64(wh[s, j])
                g[j] = acc
    cat = np.empty(2 * hid, np.float32)
    for j in range(hid):
        cat[j] = h_self[j]
        cat[hid + j] = g[j]
    _dense(cat, h0w, h0b, 0.01, tmp)
    _dense(tmp, h2w, h2b, 1.0, out)
    for j in range(2):
        out[j] = np.tanh(out[j])


_SET_KEYS = ("self_enc.0.weight", "self_enc.0.bias", "self_enc.2.weight", "self_enc.2.bias",
             "node_enc.0.weight", "node_enc.0.bias", "node_enc.2.weight", "node_enc.2.bias",
             "type_emb", "w.weight", "a_src", "a_dst",
             "head.0.weight", "head.0.bias", "head.2.weight", "head.2.bias")


def _set_numba(w: dict[str, np.ndarray], role: int, kind: int) -> Callable | None:
    if kind == 2:            # the flat (MADDPG) set actor: torch only
        return None
    return _row_by_row(_set_one, tuple(np.ascontiguousarray(w[k]) for k in _SET_KEYS), role, kind)


def _mlp_actor(w: dict[str, np.ndarray]) -> Callable:
    def forward(obs, nbr, mask):
        return np.tanh(_mlp(w, "net", (0, 2, 4), obs))
    return forward


def _gaussian_mean(w: dict[str, np.ndarray]) -> Callable:
    def forward(obs, nbr, mask):
        h = _leaky(_mlp(w, "trunk", (0, 2), obs), 0.01)
        return np.tanh(h @ w["mean.weight"].T + w["mean.bias"])
    return forward


def _forward_for(w: dict[str, np.ndarray], role: int, kind: int = 0) -> Callable | None:
    """The numpy/numba forward for weights ``w`` (state_dict names; ``kind`` the set actor's
    neighbour encoder), None for an unknown architecture."""
    if "node_enc.0.weight" in w:
        return _set_numba(w, role, kind)
    if "gat.w.weight" in w:
        return _hgam_numba(w, role)
    if "net.4.weight" in w:
        return _mlp_actor(w)
    if "trunk.2.weight" in w and "mean.weight" in w:
        return _gaussian_mean(w)
    return None


def _reference(module, obs_dim: int, nbr_dim: int, seed: int, slots: int = 2) -> tuple[np.ndarray, ...]:
    """64 random inputs, the TorchScript module's outputs for them computed in float64 (a copy of
    the module): the function both float32 forwards approximate, and the tolerance a numpy
    forward is held to (:func:`_tolerance`)."""
    import copy

    import torch

    rng = np.random.default_rng(seed)
    obs = rng.uniform(0, 1, (64, obs_dim)).astype(np.float32)
    nbr = rng.uniform(-1, 1, (64, slots, nbr_dim)).astype(np.float32)
    mask = rng.random((64, slots)) < 0.5
    exact = copy.deepcopy(module).double()
    with torch.no_grad():
        ref = exact(torch.from_numpy(obs).double(), torch.from_numpy(nbr).double(), torch.from_numpy(mask)).numpy()
        own = module(torch.from_numpy(obs), torch.from_numpy(nbr), torch.from_numpy(mask)).numpy()
    return obs, nbr, mask, ref, _tolerance(float(np.abs(own - ref).max()))


def _tolerance(torch_error: float) -> float:
    """How far a numpy forward may lie from the float64 outputs: PARITY_TOLERANCE, or twice as far
    as the TorchScript module's own float32 result lies on the same inputs (wide or large weights
    round more; the numpy forward is then held to being as faithful as the actor it stands in
    for), at most MAX_TOLERANCE."""
    return min(max(PARITY_TOLERANCE, 2.0 * torch_error), MAX_TOLERANCE)


def _checked(forward: Callable | None, obs, nbr, mask, ref, tol: float) -> Callable | None:
    if forward is None or not 0.0 < tol <= MAX_TOLERANCE:
        return None
    try:
        got = forward(obs, nbr, mask)
    except (KeyError, ValueError):
        return None
    if got.shape != ref.shape or not np.all(np.abs(got - ref) <= tol):
        return None
    return forward


def _weights(module) -> tuple[dict[str, np.ndarray], int, int]:
    w = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in module.state_dict().items()}
    return w, int(getattr(module, "role", 0)), int(getattr(module, "kind", 0))


def numpy_actor(module, obs_dim: int, nbr_dim: int, seed: int = 0, slots: int = 2) -> Callable | None:
    """A numpy forward equal to the TorchScript ``module`` (within :func:`_tolerance` of its
    float64 outputs on random inputs of ``slots`` neighbour slots, float32 weights), or None when
    the architecture is unknown or the check fails."""
    w, role, kind = _weights(module)
    return _checked(_forward_for(w, role, kind), *_reference(module, obs_dim, nbr_dim, seed, slots))


_WEIGHT = "weight:"   # npz key prefix of a state_dict entry


def write_numpy_actor(module, path: str | Path, obs_dim: int, nbr_dim: int, seed: int = 0, slots: int = 2) -> bool:
    """Write the TorchScript ``module``'s weights and 64 reference inputs with its outputs to
    ``path`` (an .npz, written to a temporary name and moved into place), for
    :func:`load_numpy_actor`; False (nothing written) when the numpy forward does not know the
    architecture or does not reproduce the module within :func:`_tolerance`."""
    w, role, kind = _weights(module)
    obs, nbr, mask, ref, tol = _reference(module, obs_dim, nbr_dim, seed, slots)
    if _checked(_forward_for(w, role, kind), obs, nbr, mask, ref, tol) is None:
        return False
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.npz")
    np.savez(tmp, role=np.int64(role), kind=np.int64(kind), check_obs=obs, check_nbr=nbr, check_mask=mask,
             check_out=ref, check_tol=np.float64(tol), **{_WEIGHT + k: v for k, v in w.items()})
    os.replace(tmp, path)
    return True


def load_numpy_actor(path: str | Path) -> Callable | None:
    """The forward written by :func:`write_numpy_actor`, without torch: it must reproduce the
    float64 outputs recorded beside the weights within the tolerance recorded with them
    (PARITY_TOLERANCE in files that record none), else None."""
    with np.load(path) as data:
        w = {k[len(_WEIGHT):]: np.ascontiguousarray(data[k]) for k in data.files if k.startswith(_WEIGHT)}
        role = int(data["role"])
        kind = int(data["kind"]) if "kind" in data.files else 0
        tol = float(data["check_tol"]) if "check_tol" in data.files else PARITY_TOLERANCE
        check = (data["check_obs"], data["check_nbr"], data["check_mask"], data["check_out"], tol)
    return _checked(_forward_for(w, role, kind), *check)
