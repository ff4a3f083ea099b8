# The view's end-to-end fleet: boat 1 virtual on the parabola of seed-6, boat 2 l-psi to it, boat 3 l-l to both
# (seed-6's first three boats, the same shapes). The tests lay it on free loopback ports (fleet_harness).
name: view-3
description: three boats for the live view's browser test (a virtual leader, an l-psi and an l-l follower)
fleet: view3
duration: 300
start: 1767225605.0
origin: {lat: -35.363262, lon: 149.165237, alt: 584}
tolerance: {l: 0.05, angle: 0.01}
defaults:
  d: 1.0
  lambda: [0.6, 0.6]
  actuators: {frame: skid, separation: 1.0, thruster: {max_forward: 400, max_reverse: 200, curve: linear}}
daemon: {rate_hz: 20, take_manual: true, arm: true, disarm_on_exit: true, neighbour_timeout_s: 1.0}
zenoh: {mode: peer, lease_s: 2.0, stale_after_s: 0.5, lost_after_s: 3.0}
boats:
  - id: 1
    law: virtual
    trajectory: {kind: parabola, vertex: [40, -16], axis_deg: 0, curvature: 0.01, speed: 1.0, t_vertex: 40}
  - id: 2
    law: lpsi
    neighbours: [1]
  - id: 3
    law: ll
    neighbours: [1, 2]
    side: left
shapes:
  rectangle:
    2: {l: 6.4031, psi_deg: 128.6598}
    3: {l: [5.0990, 11.6619]}
  triangle:
    2: {l: 6.4031, psi_deg: 128.6598}
    3: {l: [6.4031, 10.0499]}
schedule:
  - {at: 0, shape: rectangle}
