"""Robots and avatars from example-robot-data, placed in the lab frame, and Pinocchio IK to follow a wrist path."""
