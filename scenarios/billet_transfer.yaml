# yaml-language-server: $schema=./scenario.schema.json
# Billet transfer: take a hot 20 kg steel billet from the furnace hearth and put it on the
# press die, as fast as the robot can (a forging cycle is limited by how long the billet
# cools between furnace and press). Speed caps are set above what the arm can reach, so the
# planner meets the joint speed and torque limits (Table 1 motors) rather than the caps.
#
# World frame: robot base at the origin, z up. The furnace door is to the robot's right
# front (J1 at about -60 deg), the press in front (+x). The tongs grip from above (tool z
# pointing down); the TCP is between the jaws, on the billet's axis.

version: 1
name: billet_transfer
description: >-
  Furnace to press die: pick a 20 kg billet from the hearth, carry it on a blended path,
  place it on the die, return home. Cycle speeds at the robot's limits.

robot: smec6
# tool: default smec6 tongs, TCP 200 mm along the flange z axis (no offset needed)

payloads:
  billet:
    # Steel billet 100 mm diameter x 320 mm (20 kg), held across the jaws along tool x.
    mass: 20 kg
    com: [0 mm, 0 mm, 0 mm]
    # Solid cylinder: about its axis (x) and across.
    inertia: [0.025 kg m^2, 0.183 kg m^2, 0.183 kg m^2]
    # The billet, for the collision check: its axis along the tool x axis, through the TCP.
    shape: {type: cylinder, radius: 50 mm, length: 320 mm, pose: {position: [0 mm, 0 mm, 0 mm], rpy: [0 deg, 90 deg, 0 deg]}}

start:
  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]   # home: arm up, tongs pointing down

surfaces:
  hearth:                            # furnace floor the billet lies on
    position: [0.55 m, -0.95 m, 0.60 m]
    normal: [0, 0, 1]
    stiffness: 1e6 N/m
    size: [0.60 m, 0.40 m]
    thickness: 100 mm                # refractory floor
  die:                               # lower die of the press
    position: [1.10 m, 0.0 m, 0.50 m]
    normal: [0, 0, 1]
    stiffness: 2e6 N/m
    size: [0.40 m, 0.40 m]
    thickness: 150 mm                # the lower die block

# The furnace (walls around the hearth, the door raised above its opening) and the press (bed,
# columns, ram), as solids kept `clearance` away.
clearance: 10 mm

obstacles:
  furnace_back_wall:
    type: box
    size: [1.25 m, 0.20 m, 1.20 m]
    pose: {position: [0.55 m, -1.30 m, 0.60 m], rpy: [0 deg, 0 deg, 0 deg]}
  furnace_side_wall_left:
    type: box
    size: [0.15 m, 0.60 m, 1.20 m]
    pose: {position: [1.10 m, -1.00 m, 0.60 m], rpy: [0 deg, 0 deg, 0 deg]}
  furnace_side_wall_right:
    type: box
    size: [0.15 m, 0.60 m, 1.20 m]
    pose: {position: [0.00 m, -1.00 m, 0.60 m], rpy: [0 deg, 0 deg, 0 deg]}
  furnace_door:                      # raised: above the opening, behind the hearth
    type: box
    size: [1.25 m, 0.10 m, 0.60 m]
    pose: {position: [0.55 m, -1.25 m, 1.60 m], rpy: [0 deg, 0 deg, 0 deg]}
  press_bolster:
    type: box
    size: [0.90 m, 0.90 m, 0.35 m]
    pose: {position: [1.10 m, 0.0 m, 0.175 m], rpy: [0 deg, 0 deg, 0 deg]}
  press_column_left:
    type: cylinder
    radius: 150 mm
    length: 3.0 m
    pose: {position: [1.35 m, 0.85 m, 1.5 m], rpy: [0 deg, 0 deg, 0 deg]}
  press_column_right:
    type: cylinder
    radius: 150 mm
    length: 3.0 m
    pose: {position: [1.35 m, -0.85 m, 1.5 m], rpy: [0 deg, 0 deg, 0 deg]}
  press_ram:
    type: box
    size: [0.60 m, 0.60 m, 0.50 m]
    pose: {position: [1.10 m, 0.0 m, 2.20 m], rpy: [0 deg, 0 deg, 0 deg]}

segments:
  - type: move
    name: to_furnace
    to: {pose: {position: [0.55 m, -0.95 m, 0.90 m], rpy: [180 deg, 0 deg, 120 deg]}}

  - type: line
    name: enter_furnace
    to: [0.55 m, -0.95 m, 0.70 m]
    speed: {linear: 2.0 m/s, angular: 180 deg/s}

  - type: line
    name: reach_billet
    to: [0.55 m, -0.95 m, 0.65 m]    # billet axis: 50 mm above the hearth
    speed: {linear: 200 mm/s, angular: 90 deg/s}

  - type: dwell
    name: close_tongs
    duration: 0.5 s

  - type: via
    name: carry
    attach: billet                   # lifted off the hearth from here on
    points:
      - [0.55 m, -0.95 m, 0.95 m]    # straight up out of the furnace
      - [1.10 m, 0.00 m, 0.95 m]     # across to above the die
      - [1.10 m, 0.00 m, 0.60 m]     # down to 50 mm above the seat
    blend_radius: 120 mm
    speed: {linear: 2.5 m/s, angular: 180 deg/s}
    orientation: {mode: slerp, rpy: [180 deg, 0 deg, 180 deg]}

  - type: line
    name: seat_billet
    to: [1.10 m, 0.0 m, 0.55 m]      # billet resting on the die
    speed: {linear: 200 mm/s, angular: 90 deg/s}

  - type: dwell
    name: open_tongs
    detach: billet                   # on the die from here on
    duration: 0.4 s

  - type: line
    name: clear_press
    to: [1.10 m, 0.0 m, 0.95 m]
    speed: {linear: 2.5 m/s, angular: 180 deg/s}

  - type: move
    name: home
    to: {joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}
