# The safety layer's third adversarial case (issue 11): two formations meeting head-on. Two virtual
# leaders fly towards each other on lines 1 m apart, each with a follower 5 m behind; the leaders (not
# hulls) pass through each other at t = 40 s and, without the layer, so do the followers at t = 45 s.
name: safety-head-on
description: two formations meeting head-on (safety layer, issue 11)
duration: 80
defaults:
  d: 1.0
  lambda: [0.6, 0.6]
boats:
  - id: 1
    law: virtual
    trajectory: {kind: line, start: [0, 0], heading_deg: 0, speed: 1.0}
  - id: 2
    law: virtual
    trajectory: {kind: line, start: [80, 1], heading_deg: 180, speed: 1.0}
  - id: 3
    law: lpsi
    neighbours: [1]
    initial: {x: -6, y: 0, heading_deg: 0, u: 1}
  - id: 4
    law: lpsi
    neighbours: [2]
    initial: {x: 86, y: 1, heading_deg: 180, u: 1}
shapes:
  pairs:
    3: {l: 5.0, psi_deg: 180}
    4: {l: 5.0, psi_deg: 180}
schedule:
  - {at: 0, shape: pairs}
