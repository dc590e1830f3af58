"""Learned robustness metric (paper §VI): the MLP, its training, its batched queries, Eq. (5)/(6)."""
