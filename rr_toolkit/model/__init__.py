"""Robots: the registry, kinematics, dynamics, the regressor, URDF checks and home poses.

Built on :mod:`rr_toolkit.core` only.
"""
