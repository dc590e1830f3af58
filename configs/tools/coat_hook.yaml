# A single coat hook: the arm slopes down from the wall plate and turns up into a short tip.
builder: hook
mass: 80 g
params:
  plate: {size: [8 mm, 3 cm, 6 cm]}       # x (thickness), y (width), z (height)
  wire_radius: 5.5 mm
  prongs:
    - pitch: -15 deg
      path:
        - line: 4.5 cm
        - arc: {radius: 1.6 cm, angle: 15 deg}    # to horizontal: the lowest point (work)
        - arc: {radius: 1.6 cm, angle: 95 deg}
        - line: 1.0 cm
