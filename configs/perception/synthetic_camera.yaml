# The synthetic camera (maniskill_tooluse/perception/synthetic.py): a pinhole camera with lens
# distortion, blur and noise that projects the scene's convex pieces, a textured table and the printed
# ChArUco board. Its values are the truth the tests and the sim study measure the calibration against;
# they differ on purpose from the rig file's nominal camera.mount (65 mm, 0, 20 mm, no turn).
image: {width: 848, height: 480}               # px (a RealSense D435's colour mode)
intrinsics: {fx: 612.4, fy: 611.1, cx: 428.3, cy: 243.6}   # px
distortion: {k1: -0.118, k2: 0.094, p1: 0.0007, p2: -0.0005, k3: -0.021}   # OpenCV's k1 k2 p1 p2 k3 (a wide lens: ≈ 4 % at the corners)
mount: {p: [63.8 mm, 1.6 mm, 21.9 mm], rpy: [0.9 deg, -1.3 deg, 1.2 deg]}   # flange -> camera (the truth)
supersample: 2                 # the ideal image is drawn at this many times the resolution, then averaged down
blur: 0.7                      # px, Gaussian sigma of the lens (after distortion)
noise: 2.5                     # grey levels (0-255), Gaussian sigma per channel and pixel
light: {direction: [0.35, -0.25, -1.0], ambient: 0.55}    # world frame, pointing from the light; ambient share
table:
  colour: [112, 138, 164]      # BGR mean of the table top (light oak)
  contrast: 9                  # grey levels of its wood texture (standard deviation)
  grain: 4 mm                  # size of the texture's features
  resolution: 1 mm             # of the texture image
  extent: {x: [-0.45 m, 0.30 m], y: [-0.50 m, 0.50 m]}
  seed: 7                      # the texture is drawn once from this seed
board: {p: [-72 mm, 233 mm, 0.1 mm], rpy: [0 deg, 0 deg, 4 deg]}   # where the printed sheet lies (world; the rig file's camera.board is where the capture looks for it)
paper: [235, 238, 240]         # BGR of the sheet's white
colours:                       # BGR per piece-name prefix (the scissors: plastic finger rings, steel blades)
  a_ring: [52, 44, 170]
  b_ring: [52, 44, 170]
  a_shank: [165, 165, 170]
  b_shank: [165, 165, 170]
  a_blade: [200, 200, 205]
  b_blade: [200, 200, 205]
  default: [90, 90, 90]
