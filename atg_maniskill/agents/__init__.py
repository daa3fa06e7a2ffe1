"""Robots: the UR10 + parallel gripper agent (``ur10_robotiq``, registered with ManiSkill when that
module is imported) and its analytic kinematics (``kinematics``, NumPy only)."""
