"""Sensing: the cameras, the targets they see, and turning images into features.

- `cameras.config`: `CameraConfig`, the one camera configuration (YAML), and `to_camera_info`.
- `cameras.synthetic`: `SyntheticPointCamera`, the exact projection (the fast stand-in).
- `cameras.rendering`: `add_rendered_camera` (RgbdSensor + RenderEngineVtk or RenderEngineGl
  on any SceneGraph frame), `connect_to_extractor`, the half-pixel correction `CENTROID_OFFSET_PX`,
  `ColorImageNoise`.
- `cameras.display`: `x_display`, the X display GL renders on (Xvfb when there is none).
- `cameras.targets`: `TargetBoardConfig` (YAML), `target_board_sdf`, `add_target_board`.
- `cameras.dot_detection`: blobs, the initial correspondence and tracking (OpenCV, no Drake).
- `cameras.feature_extractor`: `FeatureExtractor`, the system that turns images into s, Z, L,
  and the settings every extractor shares.
- `cameras.markers`: `MarkerBoardConfig` (YAML), AprilTag/ArUco boards and their textures.
- `cameras.marker_extractor`: `MarkerExtractor`, marker corners with the dot extractor's ports.
- `cameras.lens`: OpenCV's distortion model, `ImageDistortion`, `read_through_lens`.
- `cameras.held_state`: `HeldState`, what a measurement system holds between frames.
- `cameras.depth_estimator`: estimated depth in a system; `SampledMeasurement`.
- `cameras.pose_estimation`: the target's pose by PnP (`PoseEstimation`) or the truth.
"""
