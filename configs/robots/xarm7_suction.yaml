# UFactory xArm7 with a suction cup at the flange (ScissorsHanging). Read by the simulator's agent
# (tasks/agents/xarm7_suction.py), the reach checks and the planner's arm paths (tasks/reach.py,
# planning/arm_path.py) and the xArm backend (execution/xarm.py): the one place these facts live.
# Joint limits and speed limits come from the URDF itself (its <limit> elements).
uid: xarm7_suction
urdf:
  source: mani_skill:robots/xarm7/xarm7.urdf    # ManiSkill's bundled xArm7 (UFactory's kinematics)
  flange: link_eef                              # the tool flange, where the controller's TCP offset starts
arm_joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
# The suction cup: a cylinder along the flange's z axis; the TCP sits at its lip, z pointing out of it
# (the approach direction). The derived URDF adds links suction_cup and suction_tcp.
suction:
  cup_radius: 15 mm
  cup_length: 5 cm
  grab_distance: 3 mm          # simulator: the cup grabs a body whose shapes come this close
tcp:
  link: suction_tcp
  offset: {p: [0, 0, 5 cm], rpy: [0, 0, 0]}     # flange -> TCP (must equal the cup's length)
ik_link: suction_tcp
# Upright, the cup pointing down in front of the base (rad, arm joint order).
home: [0.0, -0.5, 0.0, 0.6, 0.0, 1.1, 0.0]
# IK seeds tried after the home pose, each with joint 1 turned toward the target first: they catch
# targets whose solutions lie on other branches (far and low, folded).
ik_seeds:
  - [0.0, 0.3, 0.0, 1.2, 0.0, 0.9, 0.0]
  - [0.0, -0.9, 0.0, 0.3, 0.0, 1.3, 0.0]
tolerances:
  reach: {position: 5 mm, orientation: 0.05 rad}   # an IK solution farther than this is unreachable
  plan_reach: {position: 3 mm, orientation: 0.03 rad}  # the planner's, stricter: a planned path keeps a margin
# The simulator's joint drives (PD position control, ManiSkill's pd_joint_pos).
sim:
  stiffness: 1000.0
  damping: 100.0
  force_limit: 200.0
  disable_self_collisions: true
