"""Escape searches: the roadmap's bottleneck search with its walks and descent, its compiled Dijkstra, BIT*."""
