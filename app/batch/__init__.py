"""Batch experiments: many headless episodes (sweeps, comparisons, the walking envelope)."""
