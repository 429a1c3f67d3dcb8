"""Training HGAM and its learned baselines (MADDPG, MAAC) on the batched env.

Nothing under ``hgam_fly.learning`` is imported by the flying agent: a companion computer runs an
exported TorchScript actor (``hgam_fly.runtime``) and never installs a trainer.
"""
