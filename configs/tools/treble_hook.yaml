# A treble hook: three upturned prongs fanned out (0, +-60 deg) from one plate. Scissors hung by one
# ring on the middle prong have their second ring beside a neighbouring prong: free when hanging
# straight, blocked once they turn ~15-20 deg about the vertical; the tips are taller than the coat
# hook's, so a ring is harder to slide off.
builder: hook
mass: 150 g
params:
  plate: {size: [8 mm, 6 cm, 6 cm]}
  wire_radius: 5.5 mm
  work_prong: 0
  prongs:
    - yaw: 0 deg
      pitch: -12 deg
      path: &prong
        - line: 5.5 cm
        - arc: {radius: 1.5 cm, angle: 12 deg}
        - arc: {radius: 1.5 cm, angle: 98 deg}
        - line: 2.0 cm
    - {yaw: 60 deg, pitch: -12 deg, path: *prong}
    - {yaw: -60 deg, pitch: -12 deg, path: *prong}
