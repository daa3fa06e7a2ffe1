"""Robots: the UR10 + parallel gripper agent and its analytic kinematics."""

from atg_maniskill.agents.ur10_robotiq import UR10Robotiq

__all__ = ["UR10Robotiq"]
