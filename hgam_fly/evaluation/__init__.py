"""Evaluating policies: many seeded episodes, the paper's metrics with intervals, figures."""
