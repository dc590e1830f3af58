"""Collision checkers of the escape problems: compiled (numba, the labeller's), PhysX and FCL."""
