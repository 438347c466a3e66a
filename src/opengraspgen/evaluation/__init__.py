"""Evaluation: the `evaluate` stage (sample, refine, re-simulate and score the test objects)."""
