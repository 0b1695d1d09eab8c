"""A tiny press task: lower a spindle onto a plate and press it with 50 N for 0.4 s. The
sweep and report tests plan and run it because it is short."""

SCENARIO = """\
version: 1
name: tiny_press
robot: smec6
tool:
  offset: {position: [0 mm, 0 mm, 250 mm], rpy: [0 deg, 0 deg, 0 deg]}
payloads:
  spindle:
    mass: 6 kg
    com: [0 mm, 0 mm, -130 mm]
    inertia: [0.045 kg m^2, 0.045 kg m^2, 0.008 kg m^2]
start:
  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]
  payload: spindle
surfaces:
  plate:
    position: [0.95 m, 0.0 m, 1.10 m]
    normal: [0, 0, 1]
    stiffness: 1e5 N/m
    size: [0.30 m, 0.30 m]
segments:
  - type: line
    name: lower
    to: [0.95 m, 0.0 m, 1.10 m]
    speed: {linear: 100 mm/s, angular: 30 deg/s}
  - type: dwell
    name: press
    duration: 0.4 s
    contact:
      surface: plate
      force: {profile: ramp, from: 0 N, to: 50 N, duration: 0.3 s}
"""
