# A hand shovel with a concave belly: a trough whose sides rise 3.5 cm, open at the front, closed by
# a lip wall at the back, so a fish lying in it is held by gravity unless lifted over a wall.
builder: trough_shovel
mass: 400 g
params:
  blade_length: 20 cm
  blade_width: 14 cm
  side_height: 3.5 cm
  exponent: 2                 # parabolic cross-section
  strips: 10
  thickness: 3 mm
  back_height: 3.5 cm
  back_thickness: 4 mm
  handle:
    angle: 25 deg
    neck_length: 6 cm
    neck_radius: 1 cm
    length: 14 cm
    radius: 1.4 cm
    grasp_from_end: 4 cm
