# Scissors Hanging (paper §VII): a UFactory xArm7 with a suction cup picks the scissors from the table,
# carries them above a hook on the wall and releases them so that they hang on it. World frame: table
# top at z = 0, robot base at x = -0.615 m, wall plane at x = 0.30 m facing -x.
name: ScissorsHanging
env_id: ScissorsHanging-v1
robot: xarm7_suction
object: scissors
tools: [coat_hook, treble_hook, slatwall_hook]
default_tool: treble_hook

sim:
  sim_freq: 500 Hz
  control_freq: 100 Hz
  max_episode_steps: 150

# s_obj: the scissors' pose (SE(3)) and opening angle; the root frame is the centre of finger ring A.
# Starts: the ring centre offset along the work frame's axes (x along the hook, z up) from the hook's
# holding point, turned about those axes; the nominal orientation hangs the scissors blade-down with
# the ring's plane across the hook (scissors x -> world -z, scissors z -> along the hook). In this window
# around the wire a ring that is not threaded on it mostly collides, so most starts are hooked.
object_space:
  base: se3
  nominal: {p: [0, 0, 0], rpy: [0, 90 deg, 0]}
  bounds:
    x: [-4 cm, 3 cm]
    y: [-1.5 cm, 1.5 cm]
    z: [-2 cm, 1 cm]
    roll: [-30 deg, 30 deg]
    pitch: [-30 deg, 30 deg]
    yaw: [-30 deg, 30 deg]

# The hooks are fixed on the wall: no tool variables. Tool frame: wall plate's back face at x = 0,
# hook protruding along +x, so the nominal yaw of 180 deg points the hook toward the robot (-x).
tool_space:
  pose: {p: [0.30, 0.0, 0.40], rpy: [0, 0, 180 deg]}

energy:
  gravity: 9.81 m/s^2

escape:
  below: 12 cm             # scissors' centre of mass this far under the hook's lowest point: fell off
  beyond: 30 cm
  # The wall the hook is mounted on blocks escapes behind the hook's plate. The table is not listed: it
  # lies ~25 cm under the depth at which the scissors count as fallen, so it can neither hold nor block them.
  fixtures: [wall]

# --- simulator (maniskill_tooluse/tasks) ---------------------------------------------------------
scene:
  table: {x: [-0.45, 0.30], y: [-0.50, 0.50], thickness: 5 cm}   # ends at the wall
  # The xArm7 (0.7 m reach) stands closer than ManiSkill's usual x = -0.615 m so that it reaches both
  # the scissors on the table and the hook (~0.6 m away).
  robot_base: [-0.35, 0.0, 0.0]
  floor_z: -0.75 m
  # PhysX has no rolling friction: a ring rolling on the wire would swing for minutes. This angular
  # damping (1/s) stands in for it, so hung scissors settle within ~3 s.
  object_angular_damping: 2.0
  wall: {x: 0.30 m, thickness: 3 cm, y: [-0.50, 0.50], z: [0.0, 0.80]}   # its face is the plane x = 0.30
  # The scissors lie flat (blade A up), ring A centre at (x, y), long axis along +x rotated by yaw.
  object_start: {x: 0.0, y: -0.22, yaw: 0 deg, jitter_xy: 2 cm, jitter_yaw: 15 deg}
  # Direct control (tool_control="direct"): a free suction cup replaces the parked arm; its TCP frame
  # (z = approach direction, out of the cup) is the action's pose, each variable mapped from [-1, 1].
  cup:
    start: {p: [-0.10, 0.25, 0.45], rpy: [180 deg, 0, 0]}
    bounds:
      x: [-0.30, 0.30]
      y: [-0.40, 0.40]
      z: [0.0, 0.70]
      roll: [-180 deg, 180 deg]
      pitch: [-90 deg, 90 deg]
      yaw: [-180 deg, 180 deg]

goal:
  # success: the suction released, the scissors touching the hook (any prong), ring A moving slower than
  # max_ring_speed (a swinging pair rolls its ring on the wire; a sliding or falling one moves faster),
  # and their centre of mass at least min_height above the table
  max_ring_speed: 0.1 m/s
  min_height: 15 cm
  capture_radius: 3 cm     # reported: ring A's centre within this of the hook's work point
  rest: {speed: 0.02 m/s, angular_speed: 0.3 rad/s}   # "at_rest" (reported): every link slower

# Planner (paper §V; budgets from §VI-C). The hooks are fixed: the keyframe is the scissors' release
# pose on the hook; the way there is the scissors' escape path that keeps the most clearance from the
# hook, reversed (an insertion path that threads the ring over the hook's tip), reached from the pick by
# a VP-STO transfer. Distances in metres, times in seconds.
planner:
  keyframe:
    object: free
    iterations: 20
    popsize: 100
    sigma0: 0.3
    polish: 5
    margin: 2 mm
    fixture_margin: 2 mm     # released clear of the wall and the table (tape and fish may rest on them)
  # The suction TCP on the scissors (root frame = ring A's centre): on blade A's shank between ring A
  # and the pivot, on its top face, approaching along the scissors' -z.
  grasp: {p: [4.5 cm, -1.2 cm, 2.75 mm], rpy: [180 deg, 0, 0]}
  trajectory:
    kind: insertion
    insertion_evals: 300000        # budget of the clearance-maximizing escape search
    shortcut_margin: 2 mm          # clearance kept when straightening the insertion path
    speed: 0.08 m/s                # along the insertion path
    angular_speed: 0.6 rad/s
    pick: {approach: 8 cm, lift: 20 cm, duration: 1.5 s}
    settle: 2.5 s                  # after the release, before success is judged
    n_via: 5
    popsize: 32
    iterations: 30
    sigma0: 0.5
    v_max: [0.3, 0.3, 0.3, 1.5, 1.5, 1.5]   # cup x, y, z (m/s), roll, pitch, yaw (rad/s)
    a_max: [1.0, 1.0, 1.0, 4.0, 4.0, 4.0]
    clearance: 1 cm                # transfer: keep the scissors this far from the hook, wall and table

# Evaluation (paper §VII-B: "scissors typically fall from Coat Hook at around 18 N, from Slatwall Hook at
# 30 N, and remain on Treble Hook up to 40 N"; the test is not described). Two protocols on the same hung
# state per hook (docs/protocol.md), both pushing through the scissors' centre of mass.
disturbance:
  kind: hanging
  settle: 2 s              # free hanging after the release, before any push
  tries: 10                # keyframe seeds tried per hook until one hangs
  # quasi-static: a force along each of 10 fixed directions grows 0 -> max_force over `duration`, then holds
  ramp: {max_force: 50 N, duration: 5 s, hold: 1 s}
  # impulse: per force level, `episodes` episodes of `pulses` pushes of `duration` (the other tasks'
  # primary reading), one every `interval` control periods, in directions uniform on the sphere; then
  # `after` free; the threshold is the level at which half the episodes fall
  impulse:
    levels: [0.5 N, 1 N, 2 N, 3 N, 5 N, 8 N, 12 N, 18 N, 25 N, 35 N, 50 N]
    episodes: 20
    pulses: 100
    duration: control_period
    interval: 3
    after: 1 s
