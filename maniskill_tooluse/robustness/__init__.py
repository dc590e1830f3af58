"""Robustness labelling: collision checking, escape-energy search and partial-caging clearance."""
