# Franka Panda with its parallel gripper (TapePulling, FishScooping): ManiSkill's bundled agent, whose
# URDF, rest keyframe and drives are ManiSkill's own. Read by the reach checks and the planner's arm
# paths; joint and speed limits come from the URDF.
uid: panda
urdf:
  source: agent                # the registered ManiSkill agent's URDF
  flange: panda_link8
arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
gripper: {open: 1.0}           # the action's gripper dimension that keeps the fingers open (held tools are attached)
tcp:
  link: panda_hand_tcp
ik_link: panda_hand_tcp
home: agent_keyframe           # the agent's "rest" keyframe (fingers included)
ik_seeds:
  - [0.0, 0.9, 0.0, -1.2, 0.0, 2.1, 0.785]
  - [0.0, -0.3, 0.0, -2.6, 0.0, 2.4, 0.785]
tolerances:
  reach: {position: 5 mm, orientation: 0.05 rad}
  plan_reach: {position: 3 mm, orientation: 0.03 rad}
