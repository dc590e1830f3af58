# A wide flat shovel (dustpan-like): flat blade with a very low lip at the back and sides.
builder: flat_shovel
mass: 350 g
params:
  blade_length: 24 cm
  blade_width: 20 cm
  thickness: 4 mm
  lip_height: 8 mm
  lip_thickness: 4 mm
  handle:
    angle: 25 deg
    neck_length: 8 cm
    neck_radius: 1 cm
    length: 14 cm
    radius: 1.4 cm
    grasp_from_end: 4 cm
