# A closed stick umbrella (~95 cm) lying on its side; its J crook curls in the table plane around the
# roll's +x side. Held near the canopy's tip end, ~0.75 m back along the shaft.
builder: umbrella
mass: 450 g
params:
  crook_inner_radius: 6 cm
  crook_wire_radius: 1.1 cm   # a 2.2 cm thick crook
  crook_angle: 180 deg
  crook_tip_length: 1 cm
  shaft_radius: 6 mm
  shaft_length: 85 cm         # from the crook to the ferrule
  canopy:
    start: 22 cm              # along the shaft from the crook
    end: 82 cm
    radius_start: 3 cm        # the closed canopy's bundle
    radius_end: 1 cm
    sides: 12
  grasp_distance: 75 cm
  work_height: 2.4 cm
  arc_step: 22.5 deg
