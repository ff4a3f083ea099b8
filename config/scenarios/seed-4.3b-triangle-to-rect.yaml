# Seed Sec. 4.3, second maneuver (Fig. 13): the six boats of seed Table 1 start in the triangle behind
# a leader that an external planner moves on a half-sine, and change to the rectangle. Same shapes,
# spacing (5 m) and gains (lambda = 0.4) as seed-4.3a.
name: seed-4.3b-triangle-to-rect
description: six boats change from a triangle to a rectangle, leader on a half-sine (seed Sec. 4.3)
duration: 110
defaults:
  d: 1.0
  lambda: [0.4, 0.4]
boats:
  - id: 1
    law: track
    trajectory: {kind: half_sine, start: [0, 0], axis_deg: 0, amplitude: 20, length: 100, speed: 1.0}
  - {id: 2, law: lpsi, neighbours: [1],    initial: {slot_offset: [0.7, -0.7], heading_offset_deg: -10}}
  - {id: 3, law: ll, neighbours: [1, 2], side: left, initial: {slot_offset: [-1.0, 0.0], heading_offset_deg: 10}}
  - {id: 4, law: lpsi, neighbours: [2],    initial: {slot_offset: [0.0, -1.0], heading_offset_deg: -10}}
  - {id: 5, law: ll, neighbours: [3, 4], side: left, initial: {slot_offset: [0.7, 0.7], heading_offset_deg: 10}}
  - {id: 6, law: ll, neighbours: [3, 5], side: left, initial: {slot_offset: [-0.7, 0.7], heading_offset_deg: -10}}
shapes:
  rectangle:
    2: {l: 6.4031, psi_deg: 128.6598}
    3: {l: [5.0990, 11.6619]}
    4: {l: 6.0, psi_deg: 0.0}
    5: {l: [6.4031, 6.4031]}
    6: {l: [4.0, 5.0990]}
  triangle:
    2: {l: 6.4031, psi_deg: 128.6598}
    3: {l: [6.4031, 10.0499]}
    4: {l: 6.4031, psi_deg: 128.6598}
    5: {l: [6.4031, 10.0499]}
    6: {l: [6.4031, 10.0499]}
schedule:
  - {at: 0, shape: triangle}
  - {at: 30, shape: rectangle, over: auto, profile: slots}
