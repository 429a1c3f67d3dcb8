"""Tests of the motion models (the multirotor dynamics and its use in the batched env)."""
