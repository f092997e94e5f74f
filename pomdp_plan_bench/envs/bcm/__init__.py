"""Blind Color Matching (paper section 5.1, appendix D): a blind KUKA iiwa in PyBullet.

configurations (the 192 layouts, splits, inference; pure), kinematics (closed-form IK, the hexagon;
pure), observation (the 22- and 43-dim vectors; pure), scene (the PyBullet world), env (the
gymnasium env). Importing this package imports no pybullet; scene and env do.
"""
