# A ~28 cm fish (mackerel-sized) lying on its side: 10 links of 2.8 cm, head/body wide, tail narrow.
# Stations run nose -> tail end (11 stations for 10 links); widths are full widths in the table plane,
# thicknesses full heights. The joints droop visibly when the fish is held by its head: the 9 links
# behind the head (~0.26 kg, lever ~12 cm, ~0.3 N*m) against k = 0.15 N*m/rad reach the 35 deg limit.
builder: fish
mass: 300 g
params:
  length: 28 cm
  widths:      [2.0 cm, 5.0 cm, 6.4 cm, 7.0 cm, 7.0 cm, 6.4 cm, 5.4 cm, 4.2 cm, 2.8 cm, 1.6 cm, 3.2 cm]
  thicknesses: [1.2 cm, 2.1 cm, 2.5 cm, 2.5 cm, 2.5 cm, 2.3 cm, 2.0 cm, 1.6 cm, 1.1 cm, 0.8 cm, 0.5 cm]
  section_sides: 6           # hexagonal sections: sharp rims, flat top and bottom
  joints:
    stiffness: 0.15 N*m/rad
    damping: 0.02 N*m*s/rad   # about 0.35 of critical damping for the tail half (I ~ 5e-3 kg m^2)
    limit: 35 deg
