"""Where the learner's tensors live: ``--device auto|cpu|cuda[:N]``.

    device = resolve_device("auto")                 # cuda when torch sees a GPU, else cpu
    batch = to_device(replay.gather(idx), device)   # numpy arrays -> tensors on the device

Only the learner moves: the batched worlds, the replay, the shield and the teacher stay numpy on
the CPU, and rollout workers act on CPU copies of the actors. Checkpoints hold the device's
tensors and load onto any device (``map_location``); exported actors are always CPU TorchScript.
"""

from __future__ import annotations

import numpy as np
import torch

from hgam_fly.errors import TrainingError

DEVICES = ("auto", "cpu", "cuda")


def resolve_device(name: str) -> torch.device:
    """The torch device ``name`` means: ``auto`` is the first GPU when torch sees one and the CPU
    otherwise; ``cuda`` / ``cuda:N`` without a GPU is a :class:`TrainingError`."""
    text = str(name).strip().lower()
    if text == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if text == "cpu":
        return torch.device("cpu")
    if text == "cuda" or text.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise TrainingError(f"device {name!r} asked for, but torch sees no GPU "
                                f"(torch {torch.__version__}, CUDA build: {torch.version.cuda is not None}); "
                                "use --device cpu, or --device auto to take a GPU only where there is one.")
        dev = torch.device(text)
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise TrainingError(f"device {name!r}: torch sees {torch.cuda.device_count()} GPU(s), "
                                f"numbered 0..{torch.cuda.device_count() - 1}.")
        return dev
    raise TrainingError(f"unknown device {name!r}; expected one of auto, cpu, cuda, cuda:N.")


def to_device(arrays: dict[str, np.ndarray], device: torch.device) -> dict[str, torch.Tensor]:
    """Tensors of ``arrays`` on ``device`` (sharing memory with them on the CPU)."""
    if device.type == "cpu":
        return {k: torch.from_numpy(v) for k, v in arrays.items()}
    return {k: torch.from_numpy(v).to(device, non_blocking=True) for k, v in arrays.items()}


def module_device(module: torch.nn.Module) -> torch.device:
    """The device of ``module``'s first parameter (the CPU for a module without any)."""
    for p in module.parameters():
        return p.device
    return torch.device("cpu")


__all__ = ["DEVICES", "module_device", "resolve_device", "to_device"]
