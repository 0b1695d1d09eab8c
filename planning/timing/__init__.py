"""Time parametrization within Table 1's limits: TOPP-RA, jerk-limited re-timing, Ruckig moves, the impact-aware approach, the trajectory, and its dense verification."""
