# yaml-language-server: $schema=./scenario.schema.json
# Ladle pouring: a robot-mounted ladle scoops molten aluminium from the holding furnace,
# carries it level to the mould, pours by tipping over its lip (the ladle rotates about a
# horizontal axis through the lip, so the stream stays on the sprue) while its mass falls
# from 25 kg to the 8 kg of the empty ladle, then levels back and returns.
#
# World frame: robot base at the origin, z up; furnace to the robot's right (-y), mould in
# front (+x). As on most ladle robots the ladle's arm sticks out along the flange axis, which
# is horizontal and points away from the robot, and the bowl hangs below it; the pour is
# mostly a J6 rotation. The TCP is the pouring lip; its axes are the flange's (tool z along
# the flange axis, tool x down when level), so "level" is rpy [0 deg, 90 deg, yaw] with yaw the
# direction the ladle points in (-90 deg at the furnace, 0 deg at the mould).

version: 1
name: ladle_pouring
description: >-
  Scoop 17 kg of melt, carry the 25 kg ladle level along an arc to the mould, pour with a
  95 deg tilt about the lip while the payload decreases to 8 kg, return.

robot: smec6

# Lip in the flange frame: 250 mm out along the ladle arm (flange z), 100 mm below the axis
# (flange x, down when level) and 120 mm to the right (flange -y).
tool:
  offset: {position: [100 mm, -120 mm, 250 mm], rpy: [0 deg, 0 deg, 0 deg]}

payloads:
  ladle:
    mass: 8 kg                       # empty: steel bowl with refractory lining, and its arm
    com: [50 mm, 120 mm, 0 mm]       # TCP frame: the bowl's centre, beside and below the lip
    # At 8 kg; scales with the mass as it fills/empties.
    inertia: [0.09 kg m^2, 0.09 kg m^2, 0.12 kg m^2]
    # The bowl, for the collision check: a sphere about its centre (TCP frame).
    shape: {type: sphere, radius: 100 mm, pose: {position: [50 mm, 120 mm, 0 mm], rpy: [0 deg, 0 deg, 0 deg]}}

start:
  # Rest with the ladle level (flange horizontal): lip at (1.25, -0.12, 1.18) m.
  joints: [0 deg, -10 deg, 30 deg, 0 deg, -20 deg, 0 deg]
  payload: ladle                     # mounted on the flange

surfaces:
  mould:                             # top of the sand mould, the sprue at its centre
    position: [1.25 m, 0.0 m, 0.60 m]
    normal: [0, 0, 1]
    stiffness: 5e4 N/m               # bonded sand
    size: [0.50 m, 0.40 m]
    thickness: 300 mm                # the mould's height above the conveyor

# The holding furnace (its hearth under the bath and the walls around the dip-out well, their
# rim 100 mm above the bath; the well is open towards the robot, where the ladle arm reaches in) and the mould line (the roller
# conveyor and the next moulds on it), as solids kept `clearance` away.
clearance: 10 mm

obstacles:
  furnace_hearth:                    # below the bath, under the ladle's deepest dip
    type: box
    size: [1.00 m, 0.80 m, 0.40 m]
    pose: {position: [0.0 m, -1.35 m, 0.20 m], rpy: [0 deg, 0 deg, 0 deg]}
  furnace_back_wall:
    type: box
    size: [1.00 m, 0.15 m, 0.75 m]
    pose: {position: [0.0 m, -1.825 m, 0.375 m], rpy: [0 deg, 0 deg, 0 deg]}
  furnace_side_wall_left:
    type: box
    size: [0.15 m, 0.80 m, 0.75 m]
    pose: {position: [0.575 m, -1.35 m, 0.375 m], rpy: [0 deg, 0 deg, 0 deg]}
  furnace_side_wall_right:
    type: box
    size: [0.15 m, 0.80 m, 0.75 m]
    pose: {position: [-0.575 m, -1.35 m, 0.375 m], rpy: [0 deg, 0 deg, 0 deg]}
  conveyor:                          # the mould line's rollers, along y
    type: box
    size: [0.60 m, 2.40 m, 0.30 m]
    pose: {position: [1.25 m, 0.0 m, 0.15 m], rpy: [0 deg, 0 deg, 0 deg]}
  next_mould:                        # the mould to be poured next, beside this one
    type: box
    size: [0.50 m, 0.40 m, 0.30 m]
    pose: {position: [1.25 m, 0.55 m, 0.45 m], rpy: [0 deg, 0 deg, 0 deg]}
  poured_mould:
    type: box
    size: [0.50 m, 0.40 m, 0.30 m]
    pose: {position: [1.25 m, -0.55 m, 0.45 m], rpy: [0 deg, 0 deg, 0 deg]}

segments:
  - type: move
    name: over_furnace
    to: {pose: {position: [0.0 m, -1.25 m, 0.95 m], rpy: [0 deg, 90 deg, -90 deg]}}

  - type: line
    name: dip
    to: [0.0 m, -1.25 m, 0.62 m]     # lip below the bath surface (at 0.65 m)
    speed: {linear: 300 mm/s, angular: 45 deg/s}

  - type: dwell
    name: scoop
    duration: 1.5 s
    payload_change: {payload: ladle, mass_to: 25 kg}

  - type: line
    name: lift_full
    to: [0.0 m, -1.25 m, 0.95 m]
    speed: {linear: 200 mm/s, angular: 30 deg/s}   # slow: the melt must not slosh

  - type: arc
    name: carry_level
    # About the robot's base axis: the ladle turns with the arm and stays level.
    center: [0.0 m, 0.0 m, 0.95 m]
    axis: [0, 0, 1]
    angle: 90 deg
    orientation: {mode: slerp, rpy: [0 deg, 90 deg, 0 deg]}
    speed: {linear: 400 mm/s, angular: 30 deg/s}

  - type: line
    name: lower_to_sprue
    to: [1.25 m, 0.0 m, 0.80 m]
    speed: {linear: 200 mm/s, angular: 30 deg/s}

  - type: line
    name: pour
    to: [1.25 m, 0.0 m, 0.78 m]      # the lip follows the falling stream down by 20 mm
    # Right-handed about +x (along the ladle arm): the bowl, on the lip's left (+y), rises
    # and the melt runs over the lip.
    orientation: {mode: tilt, axis: [1, 0, 0], angle: 95 deg}
    payload_change: {payload: ladle, mass_to: 8 kg}
    speed: {linear: 50 mm/s, angular: 20 deg/s}

  - type: line
    name: level_back
    to: [1.25 m, 0.0 m, 0.90 m]
    orientation: {mode: slerp, rpy: [0 deg, 90 deg, 0 deg]}
    speed: {linear: 300 mm/s, angular: 90 deg/s}

  - type: move
    name: rest
    to: {joints: [0 deg, -10 deg, 30 deg, 0 deg, -20 deg, 0 deg]}
