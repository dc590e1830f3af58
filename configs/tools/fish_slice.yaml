# A slotted fish slice (spatula): thin flat stainless blade with four slots, plastic handle.
builder: fish_slice
mass: 120 g
params:
  blade_length: 14 cm
  blade_width: 9 cm
  thickness: 3 mm
  slots: {count: 4, width: 7 mm, length: 9 cm}
  handle:
    angle: 20 deg
    neck_length: 6 cm
    neck_radius: 4 mm
    length: 14 cm
    radius: 1.1 cm
    grasp_from_end: 4 cm
