# yaml-language-server: $schema=./scenario.schema.json
# Fettling a casting: a deburring spindle follows the parting line of a cast housing (4 lines,
# 2 arcs in the plane of the flash) pressing on it with a constant 150 N while moving at
# 50-80 mm/s, like an automatic fettling cell after shake-out.
#
# World frame: robot base at the origin, z up, the fixture in front of the robot (+x). The
# casting lies on the fixture with its parting plane horizontal at z = 0.60 m; the flash is
# ground from above, so the tool points down (rpy [180 deg, 0 deg, 180 deg]: tool z = -world z,
# tool x towards the robot, which is the wrist's natural orientation with J6 near 0).
#
# Parting line, seen from above (x forward, y left), traversed counter-clockwise:
#
#     (0.95, 0.20) <-------- (1.25, 0.20)
#          |                       \  arc 2 (three points)
#          |                   (1.35, 0.10)
#          |                       |
#          |                   (1.35, -0.10)
#          v                       /  arc 1 (centre, axis, angle)
#     (0.95,-0.20) --------> (1.25,-0.20)

version: 1
name: deburr_casting
description: >-
  Casting fettling: grind the parting-line flash of a cast housing under constant 150 N
  normal force along four lines and two arcs.

robot: smec6

# A pneumatic deburring spindle; its burr tip (the TCP) is 250 mm out along the flange axis.
tool:
  offset: {position: [0 mm, 0 mm, 250 mm], rpy: [0 deg, 0 deg, 0 deg]}

# The spindle is carried all the time; its mass matters for the torques.
payloads:
  spindle:
    mass: 6 kg
    com: [0 mm, 0 mm, -130 mm]    # TCP frame: 120 mm from the flange, towards it from the tip
    inertia: [0.045 kg m^2, 0.045 kg m^2, 0.008 kg m^2]
    # The spindle's body around the burr's shank (TCP frame), for the collision check.
    shape: {type: cylinder, radius: 45 mm, length: 160 mm, pose: {position: [0 mm, 0 mm, -170 mm], rpy: [0 deg, 0 deg, 0 deg]}}

start:
  # Arm up, tool pointing down: TCP at (0.95, 0, 1.14) m.
  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]
  payload: spindle

surfaces:
  # The casting's parting plane (cast iron on a rigid fixture; the burr and the spindle's
  # compliance make the contact softer than the iron alone).
  workpiece:
    position: [1.15 m, 0.0 m, 0.60 m]
    normal: [0, 0, 1]
    stiffness: 1e5 N/m
    size: [0.50 m, 0.50 m]
    thickness: 100 mm                # the casting, from the fixture plate to the parting plane
  fixture:
    position: [1.15 m, 0.0 m, 0.45 m]
    normal: [0, 0, 1]
    stiffness: 5e6 N/m
    size: [0.80 m, 0.80 m]
    thickness: 50 mm                 # the fixture plate

# The fixture's stand and a boss cast on the housing inside the parting line, as solids: the plan
# keeps the arm and the spindle `clearance` away from them.
clearance: 10 mm

obstacles:
  fixture_stand:
    type: box
    size: [0.80 m, 0.80 m, 0.40 m]
    pose: {position: [1.15 m, 0.0 m, 0.20 m], rpy: [0 deg, 0 deg, 0 deg]}
  casting_boss:
    type: cylinder
    radius: 80 mm
    length: 100 mm
    pose: {position: [1.15 m, 0.0 m, 0.65 m], rpy: [0 deg, 0 deg, 0 deg]}

segments:
  - type: move
    name: approach
    to: {pose: {position: [0.95 m, -0.20 m, 0.70 m], rpy: [180 deg, 0 deg, 180 deg]}}

  - type: line
    name: descend
    to: [0.95 m, -0.20 m, 0.60 m]
    speed: {linear: 50 mm/s, angular: 30 deg/s}

  - type: dwell
    name: load_force
    duration: 0.6 s
    contact:
      surface: workpiece
      force: {profile: ramp, from: 0 N, to: 150 N, duration: 0.5 s}

  - type: line
    name: edge_front
    to: [1.25 m, -0.20 m, 0.60 m]
    speed: {linear: 80 mm/s, angular: 30 deg/s}
    contact: {surface: workpiece, force: {profile: hold, value: 150 N}}

  - type: arc
    name: corner_right
    center: [1.25 m, -0.10 m, 0.60 m]
    axis: [0, 0, 1]
    angle: 90 deg
    speed: {linear: 50 mm/s, angular: 30 deg/s}
    contact: {surface: workpiece, force: {profile: hold, value: 150 N}}

  - type: line
    name: edge_far
    to: [1.35 m, 0.10 m, 0.60 m]
    speed: {linear: 80 mm/s, angular: 30 deg/s}
    contact: {surface: workpiece, force: {profile: hold, value: 150 N}}

  - type: arc
    name: corner_left
    via: [1.3207 m, 0.1707 m, 0.60 m]
    to: [1.25 m, 0.20 m, 0.60 m]
    speed: {linear: 50 mm/s, angular: 30 deg/s}
    contact: {surface: workpiece, force: {profile: hold, value: 150 N}}

  - type: line
    name: edge_back
    to: [0.95 m, 0.20 m, 0.60 m]
    speed: {linear: 80 mm/s, angular: 30 deg/s}
    contact: {surface: workpiece, force: {profile: hold, value: 150 N}}

  - type: line
    name: edge_near
    to: [0.95 m, -0.20 m, 0.60 m]
    speed: {linear: 80 mm/s, angular: 30 deg/s}
    contact: {surface: workpiece, force: {profile: hold, value: 150 N}}

  - type: dwell
    name: unload_force
    duration: 0.4 s
    contact:
      surface: workpiece
      force: {profile: ramp, from: 150 N, to: 0 N, duration: 0.3 s}

  - type: line
    name: retract
    to: [0.95 m, -0.20 m, 0.75 m]
    speed: {linear: 100 mm/s, angular: 30 deg/s}

  - type: move
    name: home
    to: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}
