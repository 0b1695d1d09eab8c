# yaml-language-server: $schema=./scenario.schema.json
# Press tending: the robot holds a 12 kg preform on the lower die while the press closes,
# pressing it down with a force that ramps up to 400 N (so the part seats flat and does not
# shift when the upper die strikes), then unloads, lifts the forged part out and drops it on
# the discharge chute.
#
# The TCP is set at the underside of the gripped part, so the contact point is the TCP and
# the die surface is where the force control acts (f = k_e * penetration of the TCP).

version: 1
name: press_tending
description: >-
  Hold a 12 kg preform on the die under a 0 -> 400 N force ramp while the press strikes,
  unload, lift the part out and drop it on the chute.

robot: smec6

# Forging tongs 200 mm + the part's lower half (60 mm): the TCP is at the part's underside.
tool:
  offset: {position: [0 mm, 0 mm, 260 mm], rpy: [0 deg, 0 deg, 0 deg]}

payloads:
  preform:
    mass: 12 kg
    com: [0 mm, 0 mm, -60 mm]        # the part's centre, 60 mm above its underside (TCP)
    # Upright steel cylinder 130 mm diameter x 120 mm: about its axis (tool z) and across.
    inertia: [0.027 kg m^2, 0.027 kg m^2, 0.025 kg m^2]
    # The part in the tongs, for the collision check: its underside is the TCP.
    shape: {type: cylinder, radius: 65 mm, length: 120 mm, pose: {position: [0 mm, 0 mm, -60 mm], rpy: [0 deg, 0 deg, 0 deg]}}

start:
  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]
  payload: preform                   # handed over by the feeder: already in the tongs

surfaces:
  die:
    position: [1.10 m, 0.0 m, 0.50 m]
    normal: [0, 0, 1]
    # Hot part on a steel die, seen through the tongs' compliance.
    stiffness: 3e5 N/m
    size: [0.40 m, 0.40 m]
    thickness: 150 mm                # the lower die block
  chute:
    position: [0.40 m, 0.90 m, 0.40 m]
    normal: [0, 0, 1]
    stiffness: 1e5 N/m
    size: [0.40 m, 0.60 m]
    thickness: 20 mm                 # the chute's sheet

# The press and the chute as solids: the plan keeps the arm, the tongs and the part `clearance`
# away from them (the lower die is the body behind the `die` surface).
clearance: 10 mm

obstacles:
  bolster:                           # press bed under the lower die
    type: box
    size: [0.90 m, 0.90 m, 0.35 m]
    pose: {position: [1.10 m, 0.0 m, 0.175 m], rpy: [0 deg, 0 deg, 0 deg]}
  column_left:                       # press columns, beside and behind the die
    type: cylinder
    radius: 150 mm
    length: 3.0 m
    pose: {position: [1.35 m, 0.85 m, 1.5 m], rpy: [0 deg, 0 deg, 0 deg]}
  column_right:
    type: cylinder
    radius: 150 mm
    length: 3.0 m
    pose: {position: [1.35 m, -0.85 m, 1.5 m], rpy: [0 deg, 0 deg, 0 deg]}
  ram:                               # the upper die on the ram, at top dead centre
    type: box
    size: [0.60 m, 0.60 m, 0.50 m]
    pose: {position: [1.10 m, 0.0 m, 2.20 m], rpy: [0 deg, 0 deg, 0 deg]}
  guard_post:                        # the press's light-curtain post, between the die and the chute:
    type: box                        # the straight joint move from the die to the chute would hit it,
    size: [0.20 m, 0.20 m, 1.40 m]   # so the planner takes that move around it (OMPL)
    pose: {position: [0.87 m, 0.57 m, 0.70 m], rpy: [0 deg, 0 deg, 0 deg]}
  chute_stand:                       # the discharge chute's stand under its sheet
    type: box
    size: [0.40 m, 0.60 m, 0.36 m]
    pose: {position: [0.40 m, 0.90 m, 0.18 m], rpy: [0 deg, 0 deg, 0 deg]}

segments:
  - type: move
    name: over_die
    to: {pose: {position: [1.10 m, 0.0 m, 0.80 m], rpy: [180 deg, 0 deg, 180 deg]}}

  - type: line
    name: lower_to_die
    to: [1.10 m, 0.0 m, 0.52 m]
    speed: {linear: 1.0 m/s, angular: 90 deg/s}

  - type: line
    name: touch_down
    to: [1.10 m, 0.0 m, 0.50 m]      # part underside on the die
    speed: {linear: 20 mm/s, angular: 30 deg/s}

  - type: dwell
    name: hold_during_stroke
    duration: 2.0 s
    contact:
      surface: die
      force: {profile: ramp, from: 0 N, to: 400 N, duration: 0.5 s}

  - type: dwell
    name: unload
    duration: 0.5 s
    contact:
      surface: die
      force: {profile: ramp, from: 400 N, to: 0 N, duration: 0.4 s}

  - type: line
    name: lift_out
    to: [1.10 m, 0.0 m, 0.85 m]
    speed: {linear: 1.0 m/s, angular: 90 deg/s}

  - type: move
    name: over_chute                 # around the guard post: re-planned by OMPL
    to: {pose: {position: [0.40 m, 0.90 m, 0.60 m], rpy: [180 deg, 0 deg, -114 deg]}}

  - type: dwell
    name: release
    detach: preform
    duration: 0.3 s

  - type: move
    name: home
    to: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}
