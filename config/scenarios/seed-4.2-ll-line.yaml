# Seed Sec. 4.2 (Fig. 7-9): vehicle 3 holds l13 = l23 = 4 m to two virtual vehicles 1 and 2 moving on
# parallel straight lines 4 m apart at 1.4 m/s. Vehicle 3 takes the place behind them (right of the
# directed line 1 -> 2 when they move East with 2 to the South of 1).
name: seed-4.2-ll-line
description: l-l follower of two virtual leaders on parallel lines (seed Sec. 4.2)
duration: 60
defaults:
  d: 1.0
  lambda: [0.4, 0.4]
boats:
  - id: 1
    law: virtual
    trajectory: {kind: line, start: [0, 0], heading_deg: 0, speed: 1.4}
  - id: 2
    law: virtual
    trajectory: {kind: line, start: [0, -4], heading_deg: 0, speed: 1.4}
  - id: 3
    law: ll
    neighbours: [1, 2]
    side: right
    initial: {x: -8, y: -6, heading_deg: 20, u: 0.5}
shapes:
  wedge: {3: {l: [4.0, 4.0]}}
schedule:
  - {at: 0, shape: wedge}
