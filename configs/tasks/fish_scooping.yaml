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
  beyond: 40 cm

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
  target_com: [0.30, 0.0, 0.12]   # the planner's goal position of the fish's centre of mass
