# Budgets of the escape searches that produce the robustness labels (tooluse-label).
# Budgets are counted in cost evaluations (collision checks), not seconds, so that a label is a pure
# function of (config, seed, sample index): interrupted and resumed runs reproduce the same rows.
search:
  resolution: 3 mm          # point displacement between checks along an edge
  k: 12                     # nearest neighbours per roadmap node
  initial_uniform: 1500     # uniform samples in the first round
  initial_local: 600        # samples around the start in the first round
  round_samples: 1500       # samples per refinement round
  patience: 3               # rounds without improvement before stopping
  min_rounds: 2
  tol_rel: 0.005            # improvement that counts, relative to the escape energy
  max_evals: 150000         # cost evaluations per label (collision queries, incl. margin queries on edges)
  max_nodes: 30000
  time_cap: 120 s           # safety cap only; never reached with the budgets above

# Before the roadmap, walks that never rise above the start's energy (MEE) or never come closer to the
# tool than the start's clearance less pcc.tol (PCC), each heading its own horizontal way (tilted down
# by `down`). Most random starts are not held: a walk that reaches the escaped region proves Q_mee = 0
# (or no partial cage) in a few thousand evaluations, where the roadmap needs up to 10^5 and sometimes
# settles on a higher escape. A held start sends every walk into a dead end and costs ~7 k evaluations
# per batch. With walks, the scissors' PCC labels take 0.06-0.08 s (median) instead of 1.1-1.7 s.
walk:
  steps: 80                 # steps per walk
  walkers: 8
  candidates: 16            # candidates per walk and step (half of them only translate)
  down: 0.1

pcc:
  tol: 0.5 mm               # ε_min must be this much below the start clearance to count as partially caged

sampling:
  max_draws: 20000          # rejection draws per start before giving up on a collision-free one

# Per-task overrides of the `search` keys, and `restarts` (independent roadmap searches sharing
# max_evals, the best answer wins; default 1). Under `walk`, overrides of the walk keys; under
# `descent`, the descent's: `fails` before its step halves (default 1), `sweeps` (1), `split` moves
# (false). Under `focus`, a `fraction` of the starts is drawn in sub-ranges of the `tool` variables and
# `object` offsets; under `settle`, a `fraction` of them is dropped onto the tool in the simulator first
# (`drop` above where it was drawn, simulated for `duration`; maniskill_tooluse/robustness/settling.py).
tasks:
  TapePulling: {}
  FishScooping:
    resolution: 4 mm
    # With one batch of 8 walks, most fish labels that came out held were not: of 52 shovel starts held
    # in either of two such labellings, a zero-energy escape turned up for 38 in one of six labellings
    # (other generators, more walks). Eight batches (64 walks) left 23 of the 52 held, 9 of them
    # falsely; starts that escape stop at the first batch that gets out (median 0.04 s per label).
    # 80 steps were too few to carry a fish off the blade: of 12 held shovel labels, 4 had a zero-energy
    # escape that a second generator found; walks of 240 steps found all 4 with the first generator,
    # in fewer evaluations than 8 batches of 80 had spent failing.
    # 8 batches of 240 steps still left false holds: of the 48 shovel starts they labelled held, 22 walk
    # out with 24 batches of 480 steps, 26 with a second generator's as well; 48 batches find 4 of
    # those 26 more (~340 k evaluations, ~7 s per held start, on ~0.2 % of the starts).
    walk: {batches: 48, steps: 480}
    # The walks' evaluations count against max_evals: a held fish spends up to ~460 k of them before the
    # roadmap starts, and the roadmap needs ~150 k more (with 150 k in all, every held start came out
    # caged). 800 k leaves the roadmap >= 140 k and the descent >= 200 k; starts that escape stop early.
    max_evals: 800000
    # Held fish are rare in the task's bounds (the shovel: ~0.1 % of uniform starts, all with the blade
    # tilted back 3-16 deg and the fish's head at most 4 cm ahead of nominal; the flat tools: none), too
    # few for the network to learn the region from. Half of the starts are drawn in that box (every tool,
    # so the three datasets stay alike); the column `focused` tells them apart.
    # A second box (2026-12-18) where the escape problem's fixtures matter: the blade on the table within
    # reach of the block (the planner's keyframes lie here: the fish scooped against the block), the
    # fish's head toward the block. Uniform draws almost never put the tool there (z up to 30 cm).
    focus:
      - fraction: 0.4
        tool: {pitch: [-16 deg, -4 deg]}
        object: {x: [-7 cm, 4 cm]}
      - fraction: 0.3
        tool: {x: [0.30, 0.45], z: [0.002, 0.03], pitch: [-10 deg, 5 deg]}
        object: {x: [-2 cm, 8 cm]}
    # The planner asks about fish that have come to rest on the blade (its rollouts), but a uniform
    # 15-D start almost never lies where a fish would rest. Half of the starts are dropped 1 cm onto the
    # tool in the simulator and labelled where they settle (column `settled`). In the shipped shovel set
    # 94 % of the focused settled starts and 31 % of the uniform settled ones are held, against 0-0.2 %
    # of the starts that were not dropped (data/labels/README.md).
    settle: {fraction: 0.5, drop: 1 cm, duration: 1.5 s}
    # Escapes generated by the simulator (robustness/physics_escape.py), tried on the starts the walks
    # leave held, before the roadmap (which runs only if no push escapes): the fish, frictionless,
    # pushed sideways by 0.3 g (then 0.6 g if no heading got out)
    # along 16 headings for up to 1.5 s; each path raised by <= 8 mm to clear the checker and checked
    # at the edge resolution, so its highest energy above the start is an upper bound, as a roadmap
    # path's is. On the 6 held shovel test rows of the scratch study above (shipped labels 31-74 mJ,
    # lowest of six roadmap labellings 0-22 mJ), checked physics paths escape at 0.0-3.0 mJ. On the
    # first 40 held test rows of the shipped shovel set (labels median 37 mJ, quartiles 22-64 mJ) every
    # physics bound is lower: median 0.15 mJ, 13 above 1 mJ, max 12 mJ (wide shovel, 8 rows: median
    # 0.08 mJ, max 1.0 mJ; fish slice, its 1 held test row: 0). 5.8 s per held shovel start (2.9 s wide
    # shovel), on cores shared with a study. Relabelled with it (2026-12-16, code
    # 19c23c5): held shovel rows 627 -> 262 of 2000 (median 32.8 -> 4.8 mJ), 4.6 s per held start; 621
    # of the 653 pushed rows came out lower, 8 higher (up to 2.9x: physics-first skips the roadmap,
    # which was lower there; taking the minimum of both would cost ~7 s more per held start).
    physics_escape: {headings: 16, accelerations: [0.3, 0.6], duration: 1.5 s}
    # Settled held fish came out held again with a second generator (12 of 12), but their values
    # differed by up to 4x: each search stops at a local optimum of its route. On 8 of them, the
    # scissors' split descent lowered the median value from 83 to 57 / 30 mJ (two generators), and two
    # independent roadmaps sharing the budget (`restarts`, the lower answer wins; both are checked
    # paths) to 25 / 24 mJ, for ~2x the time (~9 s per held start). Values still differ between
    # generators (up to 6x on one start): the held fish labels are loose upper bounds.
    # Measured 2026-12-16 on 6 held shovel test rows, each relabelled 5 more times (3 generators with
    # this budget, 2 with 4x its evaluations and restarts: 8, 30-70 s per label): the shipped labels
    # are 1.4-4.5x the lowest escape any run found, 2 of the 6 have an escape that never rises above
    # the start (false holds: the fish slides back over the rim of the tilted trough at its own
    # height), and the 4x runs still disagree (14.9 / 54.5, 0 / 45 mJ). Straight rigid escapes added
    # to the roadmap (lifted 0-45 mm, 16 headings) made the answer repeat exactly but higher: the
    # search stopped at the best lift (58.9 mJ where a plain run found 38). Not shipped.
    descent: {fails: 3, sweeps: 3, split: true}
    restarts: 2
  ScissorsHanging:
    resolution: 2 mm
    # Threaded rings need ~100-190 k evaluations before the first escape (bench/labels.py); the
    # default 150 k would label some of them caged. Easy starts stop early by patience either way.
    max_evals: 600000         # two roadmaps (restarts, below) of 300 k each
    max_nodes: 60000
    # The roadmap's best path over a threaded ring is far from the cheapest escape; the descent that
    # lowers it needs moves that only translate or only turn (a mixed move in contact collides), and
    # more than one failure before it shrinks its step. Relabelled so, the held starts' Q_mee fell to
    # a median 0.63x (treble), 0.39x (coat) and 0.47x (slatwall) of the earlier labels, lower on
    # >= 99.3 % of them, for ~50 k more evaluations per held start (tooluse-label, 1000 rows per hook).
    descent: {fails: 3, sweeps: 3, split: true}
    # After the descent a third of the held labels were still 30-100 % too high: 12 held coat-hook
    # rows relabelled with two independent roadmaps (each with the single search's budget, the lower
    # answer wins) came out lower on 4 (4.8 -> 2.9, 12.5 -> 8.9, 18.6 -> 6.8 and 8.6 -> 0 mJ, a false
    # hold) and higher on none; the first roadmap reproduces the single search's label exactly.
    # ~2.4x the time per held start (9.2 s against 3.9 s); starts that escape stop at the first.
    restarts: 2
    # Every held start's cheapest escape crosses nearly the same pass, but each search settles on its own
    # (robustness/routes.py): the best of eight converged searches from each of the coat hook's 13 held
    # bench starts crossed at 0.3159-0.3166 J, one search a median 19 % higher (in Q_mee). The pair's
    # route library (tooluse-label --routes: `starts` held starts of its own, each searched `searches`
    # times with `max_evals` / `max_nodes`, then once more given the routes so far) is in every MEE
    # search's first roadmap. With it, the coat hook's 13 held bench starts label in ~2 s (was ~11 s),
    # a median 2.3 % below the best of those eight searches (at most 4.4 % above).
    routes: {starts: 12, searches: 6, max_evals: 750000, max_nodes: 75000}
