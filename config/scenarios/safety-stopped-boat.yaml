# The safety layer's first adversarial case (issue 11): a boat stopped dead in a follower's path.
# Boat 3 flies 20 m ahead of the virtual leader until its daemon is killed at t = 2 s: its autopilot holds
# the last commands for 3 s and then goes neutral, and the hull coasts to a stop on its drag. The leader
# (virtual, not a hull) passes through it; boat 2, 6 m behind the leader, would run it down.
# `usvctl sim` with `safety: {enabled: false}` shows the collision; with the layer (default) boat 2 stops
# short and slides past, no centre closer than min_separation.
name: safety-stopped-boat
description: a boat stopped dead in a follower's path (safety layer, issue 11)
duration: 60
defaults:
  d: 1.0
  lambda: [0.6, 0.6]
boats:
  - id: 1
    law: virtual
    trajectory: {kind: line, start: [0, 0], heading_deg: 0, speed: 1.0}
  - id: 2
    law: lpsi
    neighbours: [1]
    initial: {slot_offset: [0, 0]}
  - id: 3
    law: lpsi
    neighbours: [1]
    initial: {slot_offset: [0, 0]}
shapes:
  column:
    2: {l: 6.0, psi_deg: 180}
    3: {l: 20.0, psi_deg: 3}     # 1 m to the left of the line: boat 2 can slide past on that side
schedule:
  - {at: 0, shape: column}
faults:
  - {boat: 3, at: 2, kind: killed}
