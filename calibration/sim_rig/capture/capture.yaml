# A calibration capture (tooluse-calibrate capture): per view the image, its timestamp, the measured
# joints and the flange's pose in the robot's base frame (p in mm, q a wxyz unit quaternion).
rig: hardware/sim_rig.yaml
camera: synthetic
frame: 'flange_in_base: the flange in the robot''s base frame (forward kinematics of the measured joints)'
views:
- image: view_000.png
  timestamp: 3.760000 s
  joints:
  - 0.57334700 rad
  - -0.73728800 rad
  - 0.62261600 rad
  - 0.54513800 rad
  - -0.05871100 rad
  - 1.26292000 rad
  - -0.23683500 rad
  flange_in_base:
    p:
    - 104.71402 mm
    - 264.93062 mm
    - 365.73535 mm
    q_wxyz:
    - 0.2247472089
    - 0.774014417
    - 0.5896281365
    - 0.0522401667
  corners: 35
- image: view_001.png
  timestamp: 8.180000 s
  joints:
  - 0.60055800 rad
  - -1.27127600 rad
  - 0.11031600 rad
  - 0.26189000 rad
  - 0.00017900 rad
  - 1.26398900 rad
  - -0.95430400 rad
  flange_in_base:
    p:
    - 137.14167 mm
    - 117.33900 mm
    - 393.86039 mm
    q_wxyz:
    - 0.0727245377
    - 0.688942639
    - 0.7105738156
    - 0.1231017237
  corners: 35
- image: view_002.png
  timestamp: 11.740000 s
  joints:
  - 0.92225700 rad
  - -1.50606000 rad
  - -0.15892400 rad
  - -0.07847300 rad
  - -0.56854700 rad
  - 0.98933300 rad
  - -1.23102600 rad
  flange_in_base:
    p:
    - 128.00134 mm
    - 118.38145 mm
    - 312.60308 mm
    q_wxyz:
    - 0.2190290393
    - 0.3845957699
    - 0.8778474367
    - 0.1830198121
  corners: 35
- image: view_003.png
  timestamp: 15.760000 s
  joints:
  - 0.38502800 rad
  - -0.96491300 rad
  - -0.56734400 rad
  - 0.09665300 rad
  - 0.08005500 rad
  - 0.84393400 rad
  - -1.64366500 rad
  flange_in_base:
    p:
    - 223.00014 mm
    - 3.50033 mm
    - 280.59825 mm
    q_wxyz:
    - 0.134833891
    - -0.6722805317
    - -0.691658168
    - -0.2268649093
  corners: 35
- image: view_004.png
  timestamp: 19.860000 s
  joints:
  - 0.62518500 rad
  - -1.07050400 rad
  - -0.69415400 rad
  - 0.32408000 rad
  - -0.17284100 rad
  - 0.95633100 rad
  - -2.30595800 rad
  flange_in_base:
    p:
    - 254.98542 mm
    - -10.70331 mm
    - 362.75724 mm
    q_wxyz:
    - 0.0293210421
    - 0.2900912925
    - 0.9182683648
    - 0.2679002216
  corners: 35
- image: view_005.png
  timestamp: 23.280000 s
  joints:
  - 0.90726700 rad
  - -1.20438700 rad
  - -0.64874100 rad
  - 0.03663900 rad
  - -0.71700500 rad
  - 0.67869600 rad
  - -2.37564300 rad
  flange_in_base:
    p:
    - 193.06088 mm
    - 102.55431 mm
    - 313.98451 mm
    q_wxyz:
    - 0.2086749402
    - -0.078577162
    - 0.9580803597
    - 0.17989559
  corners: 35
- image: view_006.png
  timestamp: 26.950000 s
  joints:
  - 0.93619400 rad
  - -1.79254100 rad
  - -0.30684800 rad
  - 0.05751700 rad
  - -0.53320200 rad
  - 1.25006600 rad
  - -1.88576900 rad
  flange_in_base:
    p:
    - 126.43319 mm
    - 66.71346 mm
    - 380.00734 mm
    q_wxyz:
    - 0.2340096255
    - 0.157195566
    - 0.936767504
    - 0.2073540272
  corners: 35
- image: view_007.png
  timestamp: 33.940000 s
  joints:
  - 1.64129500 rad
  - -0.63462500 rad
  - -1.47411600 rad
  - 0.62914800 rad
  - -0.00640000 rad
  - 0.75778600 rad
  - -2.93200900 rad
  flange_in_base:
    p:
    - 373.00682 mm
    - 82.17648 mm
    - 253.03939 mm
    q_wxyz:
    - 0.0873691536
    - 0.0020810512
    - -0.9509362072
    - -0.2967871797
  corners: 35
- image: view_008.png
  timestamp: 38.750000 s
  joints:
  - 0.85585600 rad
  - -0.07503600 rad
  - -0.71608800 rad
  - 1.01515900 rad
  - 0.30629700 rad
  - 1.31485600 rad
  - -2.81884500 rad
  flange_in_base:
    p:
    - 418.96267 mm
    - 77.74676 mm
    - 358.26186 mm
    q_wxyz:
    - 0.1560488591
    - -0.1416374733
    - -0.9683662666
    - -0.1336201839
  corners: 35
- image: view_009.png
  timestamp: 41.580000 s
  joints:
  - 0.73795300 rad
  - -0.00565700 rad
  - -0.66225900 rad
  - 0.91817300 rad
  - 0.45631200 rad
  - 1.24095100 rad
  - -2.37754900 rad
  flange_in_base:
    p:
    - 413.56920 mm
    - 60.91441 mm
    - 304.90684 mm
    q_wxyz:
    - 0.2232179634
    - -0.4241612431
    - -0.8692848231
    - -0.1208506393
  corners: 35
- image: view_010.png
  timestamp: 44.710000 s
  joints:
  - 0.75813100 rad
  - -0.43731400 rad
  - -0.18603500 rad
  - 0.83350400 rad
  - -0.03666900 rad
  - 1.24270000 rad
  - -2.08954500 rad
  flange_in_base:
    p:
    - 302.26218 mm
    - 183.70657 mm
    - 429.67119 mm
    q_wxyz:
    - 0.0084699635
    - -0.2241055929
    - -0.9742598135
    - -0.0228639167
  corners: 35
- image: view_011.png
  timestamp: 47.550000 s
  joints:
  - 1.03209200 rad
  - -0.10038100 rad
  - -0.38708100 rad
  - 0.87324800 rad
  - -0.14151000 rad
  - 0.96212700 rad
  - -2.53196600 rad
  flange_in_base:
    p:
    - 345.81556 mm
    - 251.47176 mm
    - 336.06749 mm
    q_wxyz:
    - 0.0253166036
    - -0.0587952584
    - 0.9974961217
    - -0.0300611779
  corners: 35
- image: view_012.png
  timestamp: 50.580000 s
  joints:
  - 0.97751500 rad
  - -0.52404600 rad
  - -0.65545200 rad
  - 0.39791700 rad
  - -0.15118400 rad
  - 0.57619100 rad
  - -2.35722400 rad
  flange_in_base:
    p:
    - 307.16118 mm
    - 115.36227 mm
    - 304.06929 mm
    q_wxyz:
    - 0.0522979474
    - 0.1559006896
    - 0.9732635681
    - 0.1603680973
  corners: 35
- image: view_013.png
  timestamp: 55.150000 s
  joints:
  - 1.02136800 rad
  - -0.57136800 rad
  - -0.21228900 rad
  - 0.37087900 rad
  - -0.62872600 rad
  - 0.75903200 rad
  - -1.61205700 rad
  flange_in_base:
    p:
    - 211.10796 mm
    - 217.16503 mm
    - 319.19341 mm
    q_wxyz:
    - 0.1991779837
    - 0.1348517631
    - 0.9704264891
    - 0.0203853379
  corners: 35
- image: view_014.png
  timestamp: 58.120000 s
  joints:
  - 0.71756000 rad
  - -0.57132900 rad
  - 0.24216400 rad
  - 0.71373600 rad
  - -0.22925300 rad
  - 1.22488800 rad
  - -1.40932200 rad
  flange_in_base:
    p:
    - 188.99561 mm
    - 258.90832 mm
    - 425.38827 mm
    q_wxyz:
    - 0.1727068357
    - 0.3530089694
    - 0.9192920435
    - -0.0214279058
  corners: 35
- image: view_015.png
  timestamp: 61.170000 s
  joints:
  - 0.78851900 rad
  - -0.39001400 rad
  - -0.23764700 rad
  - 0.89336600 rad
  - -0.06121600 rad
  - 1.38091600 rad
  - -1.22677500 rad
  flange_in_base:
    p:
    - 309.99264 mm
    - 174.94831 mm
    - 426.78556 mm
    q_wxyz:
    - 0.0314699414
    - -0.6149703811
    - -0.7866033759
    - 0.0455653611
  corners: 35
- image: view_016.png
  timestamp: 63.280000 s
  joints:
  - 0.65182600 rad
  - -0.27659300 rad
  - -0.21581000 rad
  - 0.81798800 rad
  - 0.05083600 rad
  - 1.24619100 rad
  - -0.91136900 rad
  flange_in_base:
    p:
    - 336.51545 mm
    - 157.49108 mm
    - 365.54738 mm
    q_wxyz:
    - 0.0693850577
    - -0.7803024667
    - -0.6181648243
    - 0.0646994923
  corners: 35
- image: view_017.png
  timestamp: 67.700000 s
  joints:
  - 0.79634400 rad
  - 0.44145800 rad
  - -0.26113300 rad
  - 1.43021100 rad
  - 0.07659500 rad
  - 1.55248800 rad
  - -1.27643900 rad
  flange_in_base:
    p:
    - 431.57068 mm
    - 279.14859 mm
    - 269.51246 mm
    q_wxyz:
    - 0.0794894788
    - -0.6052628012
    - -0.7484416749
    - 0.2591783624
  corners: 35
- image: view_018.png
  timestamp: 69.540000 s
  joints:
  - 0.55888900 rad
  - 0.45076500 rad
  - -0.29483300 rad
  - 1.69860500 rad
  - 0.28705900 rad
  - 1.80000800 rad
  - -1.17446800 rad
  flange_in_base:
    p:
    - 502.65359 mm
    - 196.68069 mm
    - 358.94969 mm
    q_wxyz:
    - 0.1856046726
    - -0.7292661341
    - -0.6272340834
    - 0.2007466458
  corners: 35
- image: view_019.png
  timestamp: 74.210000 s
  joints:
  - 0.73387100 rad
  - 0.60346500 rad
  - -0.38234400 rad
  - 1.85963900 rad
  - 0.27107900 rad
  - 1.84090600 rad
  - -1.93598200 rad
  flange_in_base:
    p:
    - 501.07827 mm
    - 271.25392 mm
    - 338.66756 mm
    q_wxyz:
    - 0.2082752198
    - -0.3981101809
    - -0.876839042
    - 0.1711227953
  corners: 35
skipped: []
provenance:
  command: tooluse-calibrate capture --rig sim_rig --views 20 --overwrite
  created: 2026-12-18 09:54:33 UTC
  git_commit: 97a31c7
  opencv: 5.1.0
  rig: hardware/sim_rig.yaml
  camera: synthetic
  board:
    file: configs/perception/charuco.yaml
    squares:
    - 8
    - 6
    square_length: 25 mm
    marker_length: 18 mm
    dictionary: DICT_5X5_100
    legacy_pattern: false
  seed: 0
