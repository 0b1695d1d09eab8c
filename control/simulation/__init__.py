"""The closed loop: the plan's reference, the loop itself, its log, its metrics and its video."""
