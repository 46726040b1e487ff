# The main job: the UR5-like arm with a rendered camera 5 cm out of its flange servoing on the
# dot board on the floor, from a view rotated by 60 degrees about the optical axis. These are
# the eye-in-hand kind's defaults (diagrams/scenarios/eye_in_hand.py).
kind: eye-in-hand
name: eye-in-hand
