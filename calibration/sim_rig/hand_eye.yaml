# The in-hand camera on the flange (tooluse-calibrate hand-eye): flange_to_camera maps camera points
# (OpenCV optical frame) to flange points. Every cv2.calibrateHandEye method, its residuals and its
# distance from the chosen one; uncertainty: one standard deviation per axis (flange frame): the larger of
# a bootstrap over the views and the board pose's spread over the views (per axis).
method: refined
flange_to_camera:
  p:
  - 63.80210 mm
  - 1.61257 mm
  - 21.89277 mm
  q_wxyz:
  - 0.9998488564
  - 0.0078555195
  - -0.0113734215
  - 0.0105451646
uncertainty:
  position:
  - 0.0243 mm
  - 0.0243 mm
  - 0.0243 mm
  rotation:
  - 0.01322 deg
  - 0.01322 deg
  - 0.01322 deg
  bootstrap_position:
  - 0.0064 mm
  - 0.0092 mm
  - 0.0075 mm
  bootstrap_rotation:
  - 0.00150 deg
  - 0.00094 deg
  - 0.00224 deg
  bootstrap_samples: 50
board_in_base:
  p:
  - 173.00767 mm
  - 300.84476 mm
  - 0.10350 mm
  q_wxyz:
  - 4.13235e-05
  - 0.9993904383
  - 0.0349106023
  - 8.441e-07
disagreement_of_the_five:
  position: 0.0855 mm
  rotation: 0.0010 deg
methods:
  tsai:
    flange_to_camera:
      p:
      - 63.74202 mm
      - 1.56804 mm
      - 21.90918 mm
      q_wxyz:
      - 0.9998503066
      - 0.0077984673
      - -0.0112926903
      - 0.0105367651
    reprojection_px: 0.0511
    holdout_reprojection_px: 0.0555
    board_spread:
      position: 0.0421 mm
      rotation: 0.0219 deg
    from_chosen:
      position: 0.0766 mm
      rotation: 0.0114 deg
  park:
    flange_to_camera:
      p:
      - 63.74491 mm
      - 1.57189 mm
      - 21.90629 mm
      q_wxyz:
      - 0.9998502304
      - 0.0078040971
      - -0.0112986625
      - 0.0105334274
    reprojection_px: 0.0505
    holdout_reprojection_px: 0.0547
    board_spread:
      position: 0.0418 mm
      rotation: 0.0218 deg
    from_chosen:
      position: 0.0715 mm
      rotation: 0.0105 deg
  horaud:
    flange_to_camera:
      p:
      - 63.74470 mm
      - 1.57205 mm
      - 21.90613 mm
      q_wxyz:
      - 0.9998502368
      - 0.0078033623
      - -0.0112968126
      - 0.0105353491
    reprojection_px: 0.0504
    holdout_reprojection_px: 0.0546
    board_spread:
      position: 0.0418 mm
      rotation: 0.0218 deg
    from_chosen:
      position: 0.0715 mm
      rotation: 0.0107 deg
  andreff:
    flange_to_camera:
      p:
      - 63.74490 mm
      - 1.57305 mm
      - 21.99164 mm
      q_wxyz:
      - 0.9998502215
      - 0.0078043706
      - -0.0112970899
      - 0.0105357528
    reprojection_px: 0.0812
    holdout_reprojection_px: 0.096
    board_spread:
      position: 0.0572 mm
      rotation: 0.0218 deg
    from_chosen:
      position: 0.1209 mm
      rotation: 0.0106 deg
  daniilidis:
    flange_to_camera:
      p:
      - 63.74176 mm
      - 1.57057 mm
      - 21.90744 mm
      q_wxyz:
      - 0.9998501799
      - 0.007805792
      - -0.0112975988
      - 0.010538101
    reprojection_px: 0.0515
    holdout_reprojection_px: 0.0559
    board_spread:
      position: 0.0420 mm
      rotation: 0.0218 deg
    from_chosen:
      position: 0.0750 mm
      rotation: 0.0104 deg
  refined:
    flange_to_camera:
      p:
      - 63.80210 mm
      - 1.61257 mm
      - 21.89277 mm
      q_wxyz:
      - 0.9998488564
      - 0.0078555195
      - -0.0113734215
      - 0.0105451646
    reprojection_px: 0.0468
    holdout_reprojection_px: 0.0477
    board_spread:
      position: 0.0421 mm
      rotation: 0.0229 deg
    from_chosen:
      position: 0.0000 mm
      rotation: 0.0000 deg
views:
- image: view_000.png
  corners: 35
  pnp_error_px: 0.0424
- image: view_001.png
  corners: 35
  pnp_error_px: 0.0664
- image: view_002.png
  corners: 35
  pnp_error_px: 0.0302
- image: view_003.png
  corners: 35
  pnp_error_px: 0.0629
- image: view_004.png
  corners: 35
  pnp_error_px: 0.0262
- image: view_005.png
  corners: 35
  pnp_error_px: 0.0581
- image: view_006.png
  corners: 35
  pnp_error_px: 0.0365
- image: view_007.png
  corners: 35
  pnp_error_px: 0.0506
- image: view_008.png
  corners: 35
  pnp_error_px: 0.034
- image: view_009.png
  corners: 35
  pnp_error_px: 0.0263
- image: view_010.png
  corners: 35
  pnp_error_px: 0.0296
- image: view_011.png
  corners: 35
  pnp_error_px: 0.0601
- image: view_012.png
  corners: 35
  pnp_error_px: 0.0348
- image: view_013.png
  corners: 35
  pnp_error_px: 0.0324
- image: view_014.png
  corners: 35
  pnp_error_px: 0.0289
- image: view_015.png
  corners: 35
  pnp_error_px: 0.0456
- image: view_016.png
  corners: 35
  pnp_error_px: 0.0417
- image: view_017.png
  corners: 35
  pnp_error_px: 0.0688
- image: view_018.png
  corners: 35
  pnp_error_px: 0.0463
- image: view_019.png
  corners: 35
  pnp_error_px: 0.0236
rejected: []
provenance:
  command: tooluse-calibrate hand-eye --rig sim_rig
  created: 2026-12-18 09:55:16 UTC
  git_commit: 97a31c7
  opencv: 5.1.0
  capture: calibration/sim_rig/capture
  camera: calibration/sim_rig/camera.yaml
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
