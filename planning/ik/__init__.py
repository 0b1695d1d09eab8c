"""Inverse kinematics: the TCP's kinematics, pose IK (damped, global over arm configurations), and whole paths to joint paths."""
