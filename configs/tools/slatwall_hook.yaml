# A slatwall peg: a straight level peg ~10 cm long with a short upturned tip.
builder: hook
mass: 60 g
params:
  plate: {size: [8 mm, 4 cm, 8 cm]}
  wire_radius: 5 mm
  prongs:
    - path:
        - line: 10 cm
        - arc: {radius: 1 cm, angle: 60 deg}
        - line: 1 cm
