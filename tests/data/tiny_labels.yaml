# Label budgets small enough for a test's labelling job (seconds, not hours); shared by the tests
# of the label job, its ceilings and the Ray engine.
search: {resolution: 5 mm, k: 8, initial_uniform: 150, initial_local: 80, round_samples: 150, patience: 2,
         min_rounds: 1, tol_rel: 0.01, max_evals: 40000, max_nodes: 8000, time_budget: 60 s}
walk: {steps: 20, walks: 4, candidates: 8, down: 0.1}
pcc: {tol: 0.5 mm}
sampling: {max_draws: 5000}
tasks: {}
