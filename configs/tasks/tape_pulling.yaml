# Tape Pulling (paper §VII): a Franka Panda pulls a tape roll lying flat on the table from out of its
# reach into a reachable region, using one of three tools. World frame: table top at z = 0, robot base
# at x = -0.615 m, the pull goes toward -x.
name: TapePulling
env_id: TapePulling-v1
robot: panda
object: tape_roll
tools: [cloth_hanger, umbrella, mug_tree]
default_tool: umbrella

sim:
  sim_freq: 500 Hz
  control_freq: 100 Hz
  max_episode_steps: 100

# s_obj: the roll's (x, y, yaw) on the table (SE(2)); sampled around the tool's work frame.
object_space:
  base: se2
  z: 2.45 cm               # roll centre height when lying flat (half its 4.8 cm height + 0.5 mm)
  bounds:
    x: [-8 cm, 8 cm]
    y: [-8 cm, 8 cm]
    yaw: [-180 deg, 180 deg]

# s_tool: the tool frame's (x, y, yaw) in the world; z, roll, pitch fixed by the nominal pose.
tool_space:
  pose: {p: [0.55, 0.0, 0.004], rpy: [0, 0, 0]}
  variables:
    x: [0.25, 0.95]
    y: [-0.30, 0.30]
    yaw: [-60 deg, 60 deg]

# E = F_p v·(x, y): while pulled toward -x the roll's friction drags it toward +x relative to the
# tool, i.e. the field's force -F_p v points along +x. F_p = mu m g with mu 0.5, m 0.15 kg.
energy:
  gravity: 9.81 m/s^2
  pull: {force: 0.74 N, direction: [-1, 0]}

escape:
  beyond: 25 cm            # roll centre this far from the tool's work frame: no longer held
  fixtures: []             # the table is the plane of the roll's SE(2) C-space; no other fixture

# --- simulator (maniskill_tooluse/tasks) ---------------------------------------------------------
scene:
  table: {x: [-0.45, 1.25], y: [-0.60, 0.60], thickness: 5 cm}   # top at z = 0, in front of the robot base
  robot_base: [-0.615, 0.0, 0.0]
  floor_z: -0.75 m
  # The roll's start: out of the Panda's reach, beyond every tool's nominal pose (x = 0.55 m).
  object_start: {x: 0.72, y: 0.0, jitter_xy: 2 cm, jitter_yaw: 180 deg}

goal:
  x_max: 0.45 m            # success: roll centre pulled to x <= x_max (|y| <= y_max), still lying flat
  y_max: 0.30 m
  target: [0.40, 0.0]      # s_obj^G, the roll centre's goal position (x, y): the env's distance and the planner's target
  flat_tolerance: 1 cm     # centre height within this of its resting height, axis within 10 deg of vertical

# Planner (paper §V; budgets from §VI-C). Distances in metres, times in seconds.
planner:
  keyframe:
    object: fixed          # the roll lies where it is while the tool hooks it (phase i of the paper)
    iterations: 20
    popsize: 100
    sigma0: 0.3
    polish: 5              # extra iterations refining the winning tool (0 = the paper's search only)
    margin: 1 mm           # clearance the keyframe keeps from the roll and the fixtures
  trajectory:
    start: keyframe        # T_k = 0: the pull starts at the keyframe
    keyframe_phase: 0.0
    free_end: true
    goal: {kind: root_xy}          # s_obj^G: the roll centre at the task's goal.target
    n_via: 5
    popsize: 100
    iterations: 50
    steps: 100
    sigma0: 0.5
    v_max: [0.30, 0.30, 0.8]       # per tool variable (x m/s, y m/s, yaw rad/s)
    a_max: [1.0, 1.0, 3.0]
    beta: 0.0032                   # β' of Eq. 4, per step and joule of Q̊ (docs/configs.md, docs/protocol.md)
    weights: {goal: 1.0, key_tool: 1.0, key_obj: 1.0}
    rollout_sim_freq: 200 Hz       # physics rate of the planner's rollouts (execution runs at sim_freq)
    check_candidates: 8            # execution check (not in the paper): candidates executed before one is chosen (docs/configs.md)

# Evaluation (paper §VII): at every one of the plan's steps a force of the roll's weight, at one of four
# points of its outer rim (top, bottom, left, right in the top-down view: +y, -y, -x, +x), pointing
# radially outward.
disturbance:
  kind: rim
  magnitude: weight        # m g
  # how long each step's push acts (docs/protocol.md): one control period of the executor (the
  # primary reading); plan_step (the whole plan step), physics_step (one substep) or a time ('10 ms')
  duration: control_period
  rim_points: 4
  # tooluse-eval --sweep: the same plans and force sequences on magnitudes (x weight) x durations
  sweep:
    magnitudes: [0.25, 0.5, 1.0, 1.5, 2.0]
    durations: [physics_step, control_period, plan_step]
