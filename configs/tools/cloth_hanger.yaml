# A wire clothes hanger held upright by its stem, triangle in the vertical plane across the pull: the
# bottom bar lies on the table just beyond the roll and drags it toward -x; nothing else reaches the
# roll's height near it, so the roll can slide along the bar (minimal constraint).
builder: cloth_hanger
mass: 45 g
params:
  width: 40 cm                # bottom bar, wire centre line
  shoulder_height: 16 cm      # bar to neck
  wire_radius: 2.5 mm
  stem_length: 3 cm           # twisted neck
  hook_radius: 2.2 cm
  hook_angle: 200 deg
  catch_radius: 5.5 cm        # the tape roll's outer radius
  clearance: 3 mm
  work_height: 2.4 cm         # the roll's centre height
