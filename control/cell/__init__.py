"""The simulated forging cell in MuJoCo: the scene, the robot's motors, the wrist F/T sensor and the measurements a controller gets."""
