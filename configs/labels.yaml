# Budgets of the escape searches that produce the robustness labels (tooluse-label), counted in cost
# evaluations (collision checks), not seconds: a label is a function of (config, seed, sample index).
# Why the values are what they are, with the measurements: docs/configs.md ("Label budgets").
search:
  resolution: 3 mm          # point displacement between checks along an edge (length)
  k: 12                     # nearest neighbours per roadmap node
  initial_uniform: 1500     # uniform samples in the first round
  initial_local: 600        # samples around the start in the first round
  round_samples: 1500       # samples per refinement round
  patience: 3               # rounds without improvement before stopping
  min_rounds: 2             # rounds before patience counts
  tol_rel: 0.005            # improvement that counts, relative to the escape energy
  max_evals: 150000         # cost evaluations per label (collision queries, incl. margin queries on edges)
  max_nodes: 30000          # roadmap nodes per label
  time_budget: 120 s        # safety cap only (time); never reached with the budgets above

# Walks before the roadmap: below the start's energy (MEE) or keeping the start's clearance less pcc.tol
# (PCC), each heading its own horizontal way.
walk:
  steps: 80                 # steps per walk
  walks: 8                  # walks per batch
  candidates: 16            # candidates per walk and step (half of them only translate)
  down: 0.1                 # downward component of each heading (its horizontal part: 1)

# The descent that lowers the roadmap's best path (maniskill_tooluse/robustness/search/bottleneck.py,
# _descend). Added 2026-12-18 (issue 24: a cube over a cup's rim came out 0.7-5.3 % high); the shipped
# datasets were labelled before it: their recorded budgets have no `drop`/`densify`, so `--resume`
# refuses them and `--overwrite` relabels (data/labels/README.md).
descent:
  drop: 0.33                # share of each step's candidates lowered (-z) to just above contact
  densify: true             # when the sweeps stall, halve the long edges at the path's peak and sweep again

pcc:
  tol: 0.5 mm               # ε_min must be this much below the start clearance to count as partially caged (length)

sampling:
  max_draws: 20000          # rejection draws per start before giving up on a collision-free one

# Per-task overrides of the `search` keys, and `restarts` (independent roadmap searches sharing
# max_evals, the best answer wins; default 1). `walk`: overrides of the walk keys and `batches` (default
# 1). `descent`: `fails` before its step halves (default 1), `sweeps` (1), `split` moves (false), and
# the keys above.
# `focus`: a `fraction` of the starts drawn in sub-ranges of the `tool` variables and `object` offsets.
# `settle`: a `fraction` of the starts dropped onto the tool in the simulator first (`drop` above where
# drawn, simulated for `duration`). `physics_escape`: simulator-generated escapes (`headings`,
# `accelerations` in g, `duration`). `routes`: the pair's route library (tooluse-label --routes).
tasks:
  TapePulling: {}
  FishScooping:
    resolution: 4 mm
    walk: {batches: 48, steps: 480}
    max_evals: 800000
    focus:
      - fraction: 0.4                                  # held fish: the shovel tilted back, the head near nominal
        tool: {pitch: [-16 deg, -4 deg]}
        object: {x: [-7 cm, 4 cm]}
      - fraction: 0.3                                  # the blade on the table within reach of the block
        tool: {x: [0.30, 0.45], z: [0.002, 0.03], pitch: [-10 deg, 5 deg]}
        object: {x: [-2 cm, 8 cm]}
    settle: {fraction: 0.5, drop: 1 cm, duration: 1.5 s}
    physics_escape: {headings: 16, accelerations: [0.3, 0.6], duration: 1.5 s}
    descent: {fails: 3, sweeps: 3, split: true}
    restarts: 2
  ScissorsHanging:
    resolution: 2 mm
    max_evals: 600000         # two roadmaps (restarts, below) of 300 k each
    max_nodes: 60000
    descent: {fails: 3, sweeps: 3, split: true}
    restarts: 2
    routes: {starts: 12, searches: 6, max_evals: 750000, max_nodes: 75000}
