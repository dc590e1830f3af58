"""Perception: the in-hand camera of the xArm rig, its calibration and the object's pose (SPEC §5).

* :mod:`.camera` — frames with timestamps and intrinsics from a folder, a RealSense or the synthetic camera;
* :mod:`.synthetic` — the synthetic camera (pinhole + OpenCV distortion, the table, the ChArUco sheet and
  the bodies' convex pieces), the test bench of everything here;
* :mod:`.board`, :mod:`.intrinsics`, :mod:`.hand_eye` — ChArUco detection, intrinsics, eye-in-hand
  calibration and their files (``calibration/<rig>/``);
* :mod:`.capture` — the checked views the rig moves the camera through;
* :mod:`.object_pose` — an object's pose on the table from one view (silhouette of its pieces);
* :mod:`.rig_camera`, :mod:`.pose_source` — a rig's camera and ``tooluse-run --pose-source camera``;
* :mod:`.cli` — ``tooluse-calibrate``.

It drives the rig (the capture and the look move through :mod:`maniskill_tooluse.execution`), so it
comes after execution in the one-way order; evaluation uses it.
"""
