"""Evaluation (paper §VII): random-force disturbance tests and the hook force threshold."""
