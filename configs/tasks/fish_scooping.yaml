# Fish Scooping (paper §VII): a Franka Panda scoops a compliant fish (10 links, 9 revolute joints) from
# the table, pushing it against a fixed block, and lifts it. World frame: table top at z = 0, robot
# base at x = -0.615 m.
name: FishScooping
env_id: FishScooping-v1
robot: panda
object: fish
tools: [fish_slice, wide_shovel, shovel]
default_tool: shovel

sim:
  sim_freq: 500 Hz
  control_freq: 100 Hz
  max_episode_steps: 100

# s_obj: the fish's head-link pose (SE(3)) and its 9 joint angles; sampled above the tool's blade.
object_space:
  base: se3
  nominal: {p: [10 cm, 0, 0]}   # head link 10 cm ahead of the blade centre: the fish's middle on the blade
  bounds:
    x: [-8 cm, 8 cm]
    y: [-4 cm, 4 cm]
    z: [0.3 cm, 3 cm]
    roll: [-10 deg, 10 deg]
    pitch: [-10 deg, 10 deg]
    yaw: [-30 deg, 30 deg]
  joint_sample: [-12 deg, 12 deg]   # starts lie nearly straight; the search uses the full joint limits

# s_tool: the tool frame's (x, z, pitch) in the vertical x-z plane. The tool frame's origin is the lowest
# point of the blade's underside, so z = 2 mm skims the table.
tool_space:
  pose: {p: [0.10, 0.0, 0.002], rpy: [0, 0, 0]}
  variables:
    x: [-0.10, 0.45]
    z: [0.002, 0.30]
    pitch: [-25 deg, 25 deg]

# E = m g z_com + sum over joints of ½ k α².
energy:
  gravity: 9.81 m/s^2
  elastic: true

escape:
  below: 4 cm              # the fish's centre of mass under the tool's lowest point: it fell off
  beyond: 40 cm            # ... or this far (horizontally) from the tool's work frame: it slid away
  # Fixed bodies that are obstacles of the fish's escape besides the tool (the paper's keyframe holds the
  # fish "between Shovel and the table fixture"): the table it cannot fall through and the block it is
  # pushed against. Where the table leaves no room to fall `below`, the fish escapes by sliding `beyond`.
  fixtures: [table, block]

# --- simulator (maniskill_tooluse/tasks) ---------------------------------------------------------
scene:
  table: {x: [-0.45, 0.90], y: [-0.50, 0.50], thickness: 5 cm}
  robot_base: [-0.615, 0.0, 0.0]
  floor_z: -0.75 m
  # The fish lies flat along x, head (link 0) toward +x; its tail end starts at x ≈ 0.22 m, clear of
  # every blade at the nominal tool pose (leading edges at x <= 0.22 m).
  object_start: {x: 0.486, y: 0.0, yaw: 0 deg, jitter_xy: 1 cm, jitter_yaw: 5 deg}
  # The fixed block just ahead of the fish's nose: the tool pushes the fish against it to slide under.
  block: {center: [0.535, 0.0, 2.5 cm], half_size: [2 cm, 12 cm, 2.5 cm]}

goal:
  lift_height: 8 cm        # success: the fish's centre of mass at least this high above the table,
                           # touching the tool and not the table
  target_com: [0.30, 0.0, 0.12]   # s_obj^G, the fish's centre of mass goal: the env's distance and the planner's target

# Planner (paper §V; budgets from §VI-C). Distances in metres, times in seconds.
planner:
  keyframe:
    object: free           # the fish's configuration in the tool at the keyframe is optimized too
    anchor: {axes: [x, y, z], tolerance: [3 cm, 3 cm, 5 cm]}   # ... where it lies: on the table, against the block
    iterations: 20
    popsize: 100
    sigma0: 0.3
    polish: 5
    margin: 1 mm
    # the best keyframes (spacing: a fraction of each variable's range) dropped onto the blade and scored where they rest
    settle: {candidates: 12, spacing: 0.01, drop: 1 cm, duration: 1.5 s}
  trajectory:
    start: behind_object   # the blade's leading edge `gap` behind the fish's tail, on the table
    start_offset: {gap: 1 cm, z: 2 mm, pitch: 3 deg}
    keyframe_phase: 0.5    # T_k: scooped into the keyframe halfway, then lifted
    free_end: true
    goal: {kind: com}              # s_obj^G: the fish's centre of mass at the task's goal.target_com
    n_via: 5
    popsize: 100
    iterations: 50
    steps: 100
    sigma0: 0.5
    v_max: [0.30, 0.20, 1.0]       # x m/s, z m/s, pitch rad/s
    a_max: [1.0, 1.0, 3.0]
    beta: 0.042                    # beta' rule (docs/protocol.md): 1 cm / (50 steps x 4.7 mJ), python bench/beta_rule.py FishScooping
    weights: {goal: 1.0, key_tool: 1.0, key_obj: 1.0}
    rollout_sim_freq: 500 Hz       # physics rate of the planner's rollouts: the execution's (docs/configs.md)
    check_candidates: 8            # execution check (not in the paper): candidates executed before one is chosen (docs/configs.md)

# Evaluation (paper §VII): at every step a planar (x-y) force of the fish's weight at its centre of mass
# in a random direction, plus a gravity compensation (upward, at the centre of mass) of 50-75 % of its
# weight, drawn once per episode.
disturbance:
  kind: planar_com
  magnitude: weight
  # how long each step's push acts (docs/protocol.md): one control period of the executor (the
  # primary reading); plan_step (the whole plan step), physics_step (one substep) or a time ('10 ms')
  duration: control_period
  compensation: [0.50, 0.75]
  # tooluse-eval --sweep: the same plans and force sequences on magnitudes (x weight) x durations
  sweep:
    magnitudes: [0.25, 0.5, 1.0, 1.5, 2.0]
    durations: [physics_step, control_period, plan_step]
