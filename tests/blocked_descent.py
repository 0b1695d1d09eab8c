"""A short descent of the SMEC arm onto a table, and what can be put in its way: the scenario
texts that the unplanned-contact, C-loop and late-measurement tests share."""

# smec6, tool 250 mm out, pointing down: a line down from (0.95, 0, 1.14) to (0.95, 0, 0.90) m
# at 100 mm/s; `extra` adds sections (an obstacle on the way, a fault).
SCENARIO = """\
version: 1
name: {name}
robot: smec6
tool:
  offset: {{position: [0 mm, 0 mm, 250 mm], rpy: [0 deg, 0 deg, 0 deg]}}
start:
  joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]
surfaces:
  table:
    position: [0.95 m, 0.0 m, 0.60 m]
    normal: [0, 0, 1]
    stiffness: 1e5 N/m
    size: [0.4 m, 0.4 m]
{extra}
segments:
  - type: line
    name: down
    to: [0.95 m, 0.0 m, 0.90 m]
    speed: {{linear: 100 mm/s, angular: 30 deg/s}}
"""

BLOCK = """\
obstacles:
  block:
    type: box
    size: [0.20 m, 0.20 m, 0.05 m]
    pose: {position: [0.95 m, 0.0 m, 1.00 m], rpy: [0 deg, 0 deg, 0 deg]}
"""

BLOB = """\
faults:
  - kind: unplanned_obstacle
    name: blob
    shape: sphere
    radius: 40 mm
    position: [0.95 m, 0.0 m, 0.98 m]
    at: 0 s
"""
