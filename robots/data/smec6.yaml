# smec6: the default forgepath robot, a 6-axis vertical articulated arm with a spherical wrist
# in the class of the SMEC robot of the paper (shared/paper, "A Study on Real Time Working Path
# Control of Vertical Type Robot System for the Forging and Casting Process Automation").
#
# This file is the single source of truth for the robot: forgepath generates its URDF (for
# Pinocchio) and its MJCF (for MuJoCo) from it. The paper gives only the motor data (Table 1,
# copied verbatim below); every other value is an assumption, and each says why it was chosen.
#
# Conventions: SI units except where a key names its unit (_deg, _rpm, _kW, ...). Link frames
# are the joint frames; at q = 0 every joint frame is parallel to the world frame (z up), the
# upper arm stands vertical, the forearm points along +x and the tool points along +x.

name: smec6
summary: >-
  6-axis vertical articulated forging/casting handler, 1.6 m reach, 20 kg rated payload,
  driven by the servo motors of Table 1 of the paper through assumed reducers.

# Table 1 of the paper, verbatim and in its units. The paper's row "rated weight (kW)" is the
# rated power; its "750" for joints 4-6 is 750 W. Rotor inertias in brackets are with brake.
motors_table1:
  rated_power_kW:            [2.9,   7.5,   2.9,   0.75,  0.75,  0.75]
  rated_torque_Nm:           [18.6,  48.0,  18.6,  2.39,  2.39,  2.39]
  max_torque_Nm:             [54.0,  119,   54.0,  7.16,  7.16,  7.16]
  rated_speed_rpm:           [1500,  1500,  1500,  3000,  3000,  3000]
  max_speed_rpm:             [3000,  3000,  3000,  6000,  6000,  6000]
  torque_constant_Nm_per_A:  [0.848, 0.957, 0.848, 0.476, 0.476, 0.476]
  rotor_inertia_1e-4kgm2:    [46.0,  125,   46.0,  2.10,  2.10,  2.10]
  rotor_inertia_brake_1e-4kgm2: [53.9, 133, 53.9,  2.98,  2.98,  2.98]
  allowable_load_inertia_1e-4kgm2: [253, 687.5, 253, 10.5, 10.5, 10.5]
  # Bracketed allowable load inertias (460, 1280, 460, 10.5, ...) are for the braked motors.
  allowable_load_inertia_brake_1e-4kgm2: [460, 1280, 460, 10.5, 10.5, 10.5]

# Reducers. Why these ratios: joint speed = motor max speed / N. Heavy handlers of this size run
# their main axes at 150-250 deg/s and their wrist at 300-450 deg/s; N = 80 (J1), 80 (J2),
# 80 (J3) gives 225 deg/s and N = 80, 80, 70 on the wrist gives 450/450/514 deg/s. The same
# ratios put the reflected rated torque of J2/J3 well above the gravity load of the 20 kg
# payload at full reach (checked by tests/test_smec6_plausibility.py) while fast motions of the
# stretched arm still need more than the peak torque (so Table 1 really limits planning).
# Why eta = 0.85 (main axes) and 0.80 (wrist): typical efficiency at rated load of cycloidal
# (RV) reducers on the main axes and of harmonic drives in the wrist.
# Brakes: J2 and J3 carry gravity and must hold the arm when powered off, so their motors are
# the braked variants (the bracketed rotor inertia of Table 1); the others are not.
drives:
  gear_ratio: [80, 80, 80, 80, 80, 70]
  efficiency: [0.85, 0.85, 0.85, 0.80, 0.80, 0.80]
  brake:      [false, true, true, false, false, false]

# Joint friction, joint side. Why: reducer losses of a few percent of rated torque as Coulomb
# friction, and a viscous term giving a comparable loss at about half the top speed; the wrist
# values scale with its smaller reducers.
friction:
  coulomb_Nm:        [45.0, 60.0, 30.0, 6.0, 6.0, 4.0]
  viscous_Nms_per_rad: [25.0, 30.0, 15.0, 1.5, 1.5, 1.0]

# The kinematic chain, from the base. `origin` places the joint frame in its parent's frame
# (m, and rpy in rad). Why these lengths: a 0.45 m pedestal, a 0.15 m shoulder offset, a 0.70 m
# upper arm and a 0.12 + 0.80 m elbow/forearm give 1.6 m reach, like heavy handlers for 20 kg.
# Why these masses: 90 kg turret (J1 housing, J2 motor and reducer), 50 kg upper arm, 40 kg elbow
# housing (J3 reducer, wrist motors), 20 kg forearm tube, 7 kg wrist, 2 kg flange: 209 kg moving,
# in line with the weight of industrial arms of this class. Inertias are those of the solid
# shape named in `shape` about the centre of mass, which makes them physically consistent.
links:
  - name: link1
    joint: {name: joint1, axis: [0, 0, 1], origin: {xyz: [0.0, 0.0, 0.45]}, range_deg: [-185, 185]}
    mass: 90.0
    com: [0.05, 0.0, 0.15]
    inertia_diag: [2.7188, 3.4688, 3.7875]
    shape: {box: [0.55, 0.45, 0.40]}
    visual: {radius: 0.20}
    collision:                       # turret: J1 housing up to the shoulder (J2)
      - capsule: {from: [0.0, 0.0, 0.10], to: [0.15, 0.0, 0.30], radius: 0.20}
  - name: link2
    joint: {name: joint2, axis: [0, 1, 0], origin: {xyz: [0.15, 0.0, 0.30]}, range_deg: [-80, 120]}
    mass: 50.0
    com: [0.0, 0.0, 0.30]
    inertia_diag: [3.2121, 3.1454, 0.3367]
    shape: {box: [0.18, 0.22, 0.85]}
    visual: {radius: 0.11}
    collision:                       # upper arm, J2 to J3
      - capsule: {from: [0.0, 0.0, 0.0], to: [0.0, 0.0, 0.70], radius: 0.11}
  - name: link3
    joint: {name: joint3, axis: [0, 1, 0], origin: {xyz: [0.0, 0.0, 0.70]}, range_deg: [-120, 150]}
    mass: 40.0
    com: [0.08, 0.0, 0.10]
    inertia_diag: [0.5253, 0.8333, 0.7587]
    shape: {box: [0.40, 0.26, 0.30]}
    visual: {radius: 0.13}
    collision:                       # elbow housing, J3 to the forearm root (J4)
      - capsule: {from: [0.0, 0.0, 0.0], to: [0.25, 0.0, 0.12], radius: 0.13}
  - name: link4
    joint: {name: joint4, axis: [1, 0, 0], origin: {xyz: [0.25, 0.0, 0.12]}, range_deg: [-350, 350]}
    mass: 20.0
    com: [0.30, 0.0, 0.0]
    inertia_diag: [0.064, 0.632, 0.632]
    shape: {cylinder_x: {radius: 0.08, length: 0.60}}
    visual: {radius: 0.08}
    collision:                       # forearm tube; stops short of the wrist housing
      - capsule: {from: [0.0, 0.0, 0.0], to: [0.35, 0.0, 0.0], radius: 0.08}
  - name: link5
    joint: {name: joint5, axis: [0, 1, 0], origin: {xyz: [0.55, 0.0, 0.0]}, range_deg: [-125, 125]}
    mass: 7.0
    com: [0.04, 0.0, 0.0]
    inertia_diag: [0.0275, 0.0172, 0.0275]
    shape: {cylinder_y: {radius: 0.07, length: 0.18}}
    visual: {radius: 0.07}
    collision:                       # wrist housing across the J5 axis
      - cylinder: {from: [0.0, -0.09, 0.0], to: [0.0, 0.09, 0.0], radius: 0.07}
  - name: link6
    joint: {name: joint6, axis: [1, 0, 0], origin: {xyz: [0.10, 0.0, 0.0]}, range_deg: [-350, 350]}
    mass: 2.0
    com: [0.03, 0.0, 0.0]
    inertia_diag: [0.0036, 0.0024, 0.0024]
    shape: {cylinder_x: {radius: 0.06, length: 0.06}}
    visual: {radius: 0.06}
    collision:                       # J6 flange disc, up to the mounting face
      - cylinder: {from: [0.0, 0.0, 0.0], to: [0.08, 0.0, 0.0], radius: 0.06}

# Collision solids (planning/collision checks them with coal; the URDF gets them as <collision>,
# the MJCF as geoms of group 3). Why these: capsules along each link from its joint to the next,
# with the radii of `visual`, so they cover the arm as drawn; they are shortened where a wrist
# joint folds (the forearm capsule ends 0.13 m before J5, the wrist housing is a cylinder across
# the J5 axis, the flange a disc), so that links two apart do not touch anywhere in the joint
# ranges of J5. Links next to each other (joint parent and child) always overlap at their joint
# and are never checked against each other. Only for collisions: inertias come from `shape`.
base_collision:                      # the pedestal, floor to J1
  - cylinder: {from: [0.0, 0.0, 0.0], to: [0.0, 0.0, 0.45], radius: 0.22}

# The flange frame (ISO 9409 mounting face) in link6's frame: 0.08 m out along the J6 axis, its
# z axis along the J6 axis (rotated +90 deg about y) so tools are specified with z = approach.
flange:
  parent: link6
  origin: {xyz: [0.08, 0.0, 0.0], rpy: [0.0, 1.5707963267948966, 0.0]}

# Default tool centre point in the flange frame. Why: a 0.20 m forging tong; scenarios override it.
tool:
  origin: {xyz: [0.0, 0.0, 0.20]}
