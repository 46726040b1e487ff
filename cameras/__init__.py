"""Sensing: the cameras, the targets they see, and turning images into features.

- `cameras.config`: `CameraConfig`, the one camera configuration (YAML), `BelievedIntrinsics`,
  and `to_camera_info`.
- `cameras.synthetic`: `SyntheticPointCamera`, the exact projection (the fast stand-in).
- `cameras.rendering`: `add_rendered_camera` (RgbdSensor + RenderEngineVtk or RenderEngineGl
  on any SceneGraph frame), `connect_to_extractor`, the half-pixel correction `CENTROID_OFFSET_PX`,
  `ColorImageNoise`.
- `cameras.display`: `x_display`, the X display GL renders on (Xvfb when there is none).
- `cameras.lens`: OpenCV's distortion model, `ImageDistortion`, `read_through_lens`.
- `cameras.targets`: `TargetBoardConfig` (YAML), `target_board_sdf`, `add_target_board` (dots,
  or a filled polygon).
- `cameras.markers`: `MarkerBoardConfig` (YAML), AprilTag/ArUco boards and their textures.
- `cameras.textured_face`: a board's printed face, as the renderers texture it.
- `cameras.textures`: the built-in value-noise texture, or a texture file.
- `cameras.photometric_camera`: a textured rectangle's exact image, its printed board, and the
  grey, downsampled extractor of the photometric task.
- `cameras.dot_detection`: blobs, the initial correspondence and tracking (OpenCV, no Drake).
- `cameras.feature_extractor`: `FeatureExtractor`, the system that turns images of dots into s,
  Z, L, and the settings every extractor shares.
- `cameras.corner_extractor`: what the extractors of corners share.
- `cameras.marker_extractor`: `MarkerExtractor`, marker corners with the dot extractor's ports.
- `cameras.polygon_edges`, `cameras.polygon_extractor`: a dark polygon's corners from its
  fitted sides, and its extractor (lines and moments).
- `cameras.held_state`: `HeldState`, what a measurement system holds between frames.
- `cameras.depth_estimator`: estimated depth in a system; `SampledMeasurement`.
- `cameras.pose_estimation`: the target's pose by PnP (`PoseEstimation`) or the truth.
- `cameras.chessboard`, `cameras.charuco`: calibration boards; `cameras.calibration`: camera
  calibration simulated end to end; `cameras.calibration_files`: OpenCV's and ROS's files.
"""
