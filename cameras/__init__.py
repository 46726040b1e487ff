"""Offscreen pinhole camera rendering: camera configuration, RgbdSensor mounting, target scenes.

- `cameras.config`: `RenderedCameraConfig` (YAML) and `to_camera_info`.
- `cameras.rendering`: `add_rendered_camera` (RgbdSensor + RenderEngineVtk on any SceneGraph
  frame), `connect_to_extractor`, the half-pixel correction `VTK_CENTROID_OFFSET_PX`,
  `ColorImageNoise`.
- `cameras.targets`: `TargetBoardConfig` (YAML), `target_board_sdf`, `add_target_board`.
"""
