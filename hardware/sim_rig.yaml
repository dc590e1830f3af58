# The sim-backed fake of the paper's rig: hardware/xarm7_suction.yaml with the controller replaced by
# FakeXArmAPI, whose joints follow the streamed joint targets in the ScissorsHanging simulator (the xArm7
# with its suction cup). Every other value is the real rig file's, so a plan that passes the envelope
# here passes it there (tests/execution/test_rig.py compares the two). Runs with
#   tooluse-run --task ScissorsHanging --backend xarm --rig hardware/sim_rig.yaml
robot: xarm7_suction                 # configs/robots/xarm7_suction.yaml: joints, URDF, TCP, kinematics
task: ScissorsHanging
controller:
  kind: sim_fake                     # FakeXArmAPI's joints follow the streamed targets in the simulator
  address: sim                       # (no network)
  connect_timeout: 5 s
base_in_world: {p: [-0.35 m, 0 m, 0 m], rpy: [0 deg, 0 deg, 0 deg]}   # the base's origin and yaw on the table
tcp:
  offset: {p: [0 mm, 0 mm, 50 mm], rpy: [0 deg, 0 deg, 0 deg]}   # flange -> cup lip; must equal the robot description's
  payload:
    mass: 80 g                       # cup, fitting and hose on the flange
    center_of_gravity: [0 mm, 0 mm, 25 mm]   # in the flange frame
suction:
  hardware_version: 1                # 1: plug-in (tool I/O 0/1), 2: contact connection (I/O 3/4)
  timeout: 3 s                       # set_vacuum_gripper(True, wait=True): no pick confirmed by then -> stop
# The safety envelope. The backend checks every control sample against it before sending anything,
# and sets the controller's reduced mode to the same box, speeds and joint ranges (read back and compared).
workspace:                           # world frame: where the TCP may be
  x: [-0.40 m, 0.28 m]               # the wall's face is at 0.30 m
  y: [-0.40 m, 0.40 m]
  z: [0 mm, 650 mm]
  margin: 5 mm                       # every sample stays this far inside the box
table_height: 0 mm                   # the table top in the world frame (the box may not go below it)
joint_ranges:                        # inside the URDF's (configs/robots: the xArm7's own ranges)
  joint1: [-170 deg, 170 deg]
  joint2: [-115 deg, 115 deg]
  joint3: [-170 deg, 170 deg]
  joint4: [-8 deg, 220 deg]
  joint5: [-170 deg, 170 deg]
  joint6: [-95 deg, 178 deg]
  joint7: [-355 deg, 355 deg]
limits:                              # software caps on every sample; the controller gets the speeds too
  tcp_speed: 150 mm/s
  joint_speed: 60 deg/s
  tcp_acc: 1000 mm/s^2
  joint_acc: 300 deg/s^2
  joint_step: 0.8 deg                # per control period
  tcp_step: 2 mm                     # per control period
collision_sensitivity: 3             # 1 (least) .. 5; 0 would switch collision detection off
self_collision_detection: true
control:
  mode: servo_joint                  # set_mode(1): joint targets streamed with set_servo_angle_j
  period: 10 ms
tolerances:
  start: 0.5 deg                     # first joints vs measured: farther -> a slow approach move first
  approach_speed: 0.25               # of limits.joint_speed
  tracking: {joint: 3 deg, position: 1 cm}   # measured vs commanded: farther -> stop
# The in-hand camera (maniskill_tooluse/perception, calibration/README.md). With controller.kind sim_fake
# the synthetic camera (configs/perception/synthetic_camera.yaml) stands in for the device.
camera:
  kind: realsense                    # realsense (pyrealsense2, imported only when used) or folder (replayed images)
  serial: any                        # MEASURE: the camera's serial number (rs-enumerate-devices), or any
  width: 848                         # px, the colour stream
  height: 480
  fps: 30 Hz
  mount: {p: [65 mm, 0 mm, 20 mm], rpy: [0 deg, 0 deg, 0 deg]}   # MEASURE roughly (the bracket's drawing): flange -> camera; the hand-eye calibration measures it
  look: {p: [0 mm, -220 mm, 400 mm], rpy: [180 deg, 0 deg, 0 deg]}  # the TCP pose (world) from which the scissors on the table are looked at
  board: {p: [-80 mm, 240 mm, 0 mm], rpy: [0 deg, 0 deg, 0 deg]}    # where the ChArUco board lies for the capture (world, roughly)
  keep_out:                          # the camera's moves (capture, look) keep the wrist, camera and TCP out of these (world): the hooks
    - {x: [150 mm, 300 mm], y: [-100 mm, 100 mm], z: [280 mm, 520 mm]}
