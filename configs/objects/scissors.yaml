# Household scissors, ~19 cm long: two halves with finger rings (inner diameter 2.4 cm, 6 mm thick
# wire), flat shanks and 9 cm blades, one pivot. Blade A (link 0) lies above blade B.
builder: scissors
mass: 90 g
params:
  ring_inner_radius: 1.2 cm   # a 5.5 mm-radius hook wire leaves 6.5 mm margin
  ring_wire_radius: 3 mm
  ring_segments: 10
  ring_spacing: 4.2 cm        # centre-to-centre across the scissors' axis
  pivot_x: 7.0 cm             # pivot ahead of ring A's centre along the long axis
  blade_length: 9 cm
  blade_width: 1.6 cm         # at the pivot
  tip_width: 3 mm
  shank_width: 8 mm
  thickness: 2.5 mm           # each half's flat parts
  layer_gap: 0.5 mm           # z gap between the two halves' flat parts
  max_opening: 40 deg
  joint_damping: 0.002 N*m*s/rad
