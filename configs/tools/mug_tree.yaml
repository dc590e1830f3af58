# A mug tree held upside down: the post points down through the roll's 7.6 cm core, the round base on
# top with a knob for the gripper, six pegs angled downward above the roll's 4.8 cm height.
builder: mug_tree
mass: 600 g
params:
  post_length: 30 cm          # tip (table plane) to the base's underside
  post_radius: 1.2 cm
  base_radius: 8 cm
  base_thickness: 1.5 cm
  base_sides: 16
  knob_radius: 1.5 cm
  knob_length: 4 cm
  pegs:
    count: 6
    radius: 5 mm
    length: 7 cm
    angle_down: 35 deg        # (upright: pointing 35 deg upward)
    attach_heights: [13 cm, 16 cm]
    min_height: 6 cm
  work_height: 2.4 cm
