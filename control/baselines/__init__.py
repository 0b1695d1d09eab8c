"""The controllers industry uses, to compare with: joint PID and computed torque."""
