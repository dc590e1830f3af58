"""Planning (paper §V): CMA-ES keyframe optimization and VP-STO trajectory optimization."""
