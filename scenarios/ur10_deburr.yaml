# yaml-language-server: $schema=./scenario.schema.json
# An external arm: the UR10 of example-robot-data (its URDF, meshes and effort limits, loaded
# through a package:// URI from the installed wheel) deburrs the top edge of a plate on a stand,
# pressing 50 N along a 100 mm line at 40 mm/s, well inside its 1.3 m reach.
#
# World frame: robot base at the origin, z up. At the start pose the flange points down 0.69 m
# in front of the base (x) and 0.16 m to its left (y, the UR's shoulder offset); the plate's top
# is 0.30 m high, under the tool.

version: 1
name: ur10_deburr
description: >-
  UR10 (URDF of example-robot-data) deburring a plate edge under a constant 50 N normal force
  along a 100 mm line.

robot:
  file: package://example-robot-data/robots/ur_description/urdf/ur10_robot.urdf
  tool_frame: tool0

# A small deburring spindle: the burr tip (TCP) 150 mm out along the flange axis (tool0 z).
tool:
  offset: {position: [0 mm, 0 mm, 150 mm], rpy: [0 deg, 0 deg, 0 deg]}
  # The spindle body around the burr's shank (TCP frame), ending 30 mm before the tip.
  shape: {type: cylinder, radius: 35 mm, length: 110 mm, pose: {position: [0 mm, 0 mm, -85 mm], rpy: [0 deg, 0 deg, 0 deg]}}

payloads:
  spindle:
    mass: 2 kg
    com: [0 mm, 0 mm, -80 mm]
    inertia: [0.004 kg m^2, 0.004 kg m^2, 0.001 kg m^2]

start:
  # Elbow up, wrist down: TCP at (0.69, 0.16, 0.50) m.
  joints: [0 deg, -90 deg, 90 deg, -90 deg, -90 deg, 0 deg]
  payload: spindle

surfaces:
  plate:
    position: [0.80 m, 0.16 m, 0.30 m]
    normal: [0, 0, 1]
    stiffness: 1e5 N/m
    size: [0.40 m, 0.30 m]
    thickness: 50 mm

clearance: 10 mm

obstacles:
  stand:
    type: box
    size: [0.40 m, 0.30 m, 0.25 m]
    pose: {position: [0.80 m, 0.16 m, 0.125 m], rpy: [0 deg, 0 deg, 0 deg]}

segments:
  - type: move
    name: approach
    to: {pose: {position: [0.73 m, 0.16 m, 0.34 m], rpy: [180 deg, 0 deg, -90 deg]}}
    speed: {linear: 100 mm/s, angular: 30 deg/s}   # the URDF has no acceleration limits: keep it gentle

  - type: line
    name: descend
    to: [0.73 m, 0.16 m, 0.30 m]
    speed: {linear: 30 mm/s, angular: 30 deg/s}

  - type: dwell
    name: load_force
    duration: 0.5 s
    contact:
      surface: plate
      force: {profile: ramp, from: 0 N, to: 50 N, duration: 0.4 s}

  - type: line
    name: deburr
    to: [0.83 m, 0.16 m, 0.30 m]
    speed: {linear: 40 mm/s, angular: 30 deg/s}
    contact: {surface: plate, force: {profile: hold, value: 50 N}}

  - type: dwell
    name: unload_force
    duration: 0.3 s
    contact:
      surface: plate
      force: {profile: ramp, from: 50 N, to: 0 N, duration: 0.25 s}

  - type: line
    name: retract
    to: [0.83 m, 0.16 m, 0.38 m]
    speed: {linear: 60 mm/s, angular: 30 deg/s}
