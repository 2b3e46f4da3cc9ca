"""Experiments: evaluation of heuristics and the paper's experiment end to end (needs torch)."""
