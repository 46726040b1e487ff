"""Offscreen pinhole camera rendering: camera configuration, RgbdSensor mounting, target scenes."""
