# A wire clothes hanger lying flat on the table, held by its twisted stem (toward -x); the roll sits
# inside the triangle against the bottom bar, which pulls it toward -x.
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
