# A free-flying camera servoing on four points, a 0.2 m square, from 1 m away, shifted by
# 0.1 m and rotated by 45 degrees about its optical axis; the desired view is from 0.75 m.
# These are the free-camera kind's defaults (diagrams/scenarios/free_camera.py).
kind: free-camera
name: free-camera
