# Seed Sec. 4.3, first maneuver (Fig. 10-12): six boats with the structure of seed Table 1 start in a
# rectangle (3 abreast, 2 deep) behind a leader that an external planner moves on a parabola, and
# change to a triangle with the leader at the apex. Spacing 5 m; lambda = 0.4 for every law.
#
#   rectangle (x forward, y left)         triangle
#        4   1   3                              1
#        2   5   6                           2     3
#                                         4     5     6
#
# Table 1: 2 l-psi to 1 | 3 l-l to 1 & 2 | 4 l-psi to 2 | 5 l-l to 3 & 4 | 6 l-l to 3 & 5.
name: seed-4.3a-rect-to-triangle
description: six boats change from a rectangle to a triangle, leader on a parabola (seed Sec. 4.3)
duration: 100
defaults:
  d: 1.0
  lambda: [0.4, 0.4]
boats:
  - id: 1
    law: track
    trajectory: {kind: parabola, vertex: [40, -16], axis_deg: 0, curvature: 0.01, speed: 1.0, t_vertex: 40}
  - {id: 2, law: lpsi, neighbours: [1],    initial: {slot_offset: [-1.0, 0.0], heading_offset_deg: 10}}
  - {id: 3, law: ll, neighbours: [1, 2], side: left, initial: {slot_offset: [0.7, 0.7], heading_offset_deg: -10}}
  - {id: 4, law: lpsi, neighbours: [2],    initial: {slot_offset: [0.0, 1.0], heading_offset_deg: 10}}
  - {id: 5, law: ll, neighbours: [3, 4], side: left, initial: {slot_offset: [-0.7, -0.7], heading_offset_deg: -10}}
  - {id: 6, law: ll, neighbours: [3, 5], side: left, initial: {slot_offset: [1.0, 0.0], heading_offset_deg: 10}}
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
  - {at: 0, shape: rectangle}
  - {at: 30, shape: triangle, over: auto, profile: slots}
