# The in-hand camera's intrinsics (tooluse-calibrate camera): OpenCV's pinhole model with k1 k2 p1 p2 k3.
# camera_matrix, uncertainty (one standard deviation) and errors in px; views used and rejected.
image_size:
- 848
- 480
camera_matrix:
  fx: 612.612356
  fy: 611.343672
  cx: 428.164088
  cy: 243.758414
distortion:
  k1: -0.12865014
  k2: 0.18921522
  p1: 0.00077141
  p2: -0.00059848
  k3: -0.26363633
uncertainty:
  fx: 0.171507
  fy: 0.175764
  cx: 0.21871
  cy: 0.207931
  k1: 0.002724
  k2: 0.038764
  p1: 8.5e-05
  p2: 8.9e-05
  k3: 0.155213
rms_reprojection_error: 0.0446
views:
- image: view_000.png
  corners: 35
  error_px: 0.0424
- image: view_001.png
  corners: 35
  error_px: 0.0664
- image: view_002.png
  corners: 35
  error_px: 0.0302
- image: view_003.png
  corners: 35
  error_px: 0.0629
- image: view_004.png
  corners: 35
  error_px: 0.0262
- image: view_005.png
  corners: 35
  error_px: 0.0581
- image: view_006.png
  corners: 35
  error_px: 0.0365
- image: view_007.png
  corners: 35
  error_px: 0.0506
- image: view_008.png
  corners: 35
  error_px: 0.034
- image: view_009.png
  corners: 35
  error_px: 0.0263
- image: view_010.png
  corners: 35
  error_px: 0.0296
- image: view_011.png
  corners: 35
  error_px: 0.0601
- image: view_012.png
  corners: 35
  error_px: 0.0348
- image: view_013.png
  corners: 35
  error_px: 0.0324
- image: view_014.png
  corners: 35
  error_px: 0.0289
- image: view_015.png
  corners: 35
  error_px: 0.0456
- image: view_016.png
  corners: 35
  error_px: 0.0417
- image: view_017.png
  corners: 35
  error_px: 0.0688
- image: view_018.png
  corners: 35
  error_px: 0.0463
- image: view_019.png
  corners: 35
  error_px: 0.0236
rejected: []
provenance:
  command: tooluse-calibrate camera --rig sim_rig
  created: 2026-12-18 09:54:58 UTC
  git_commit: 97a31c7
  opencv: 5.1.0
  images: calibration/sim_rig/capture
  board:
    file: configs/perception/charuco.yaml
    squares:
    - 8
    - 6
    square_length: 25 mm
    marker_length: 18 mm
    dictionary: DICT_5X5_100
    legacy_pattern: false
  rig: hardware/sim_rig.yaml
