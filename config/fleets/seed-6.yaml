# The seed's Table 1 fleet flying the Sec. 4.3a maneuver (rectangle to triangle) as a deployed fleet:
# boat 1 is the virtual group leader on the parabola (`usvctl leader`), boats 2-6 are real boats (SITL or
# water), each run by its own `usvctl run` daemon. `usvctl fleet up config/fleets/seed-6.yaml` runs it all
# locally on 127.0.0.1; docker-compose.yml runs it as containers.
#
#   rectangle (x forward, y left)         triangle
#        4   1   3                              1
#        2   5   6                           2     3
#                                         4     5     6
name: seed-6
description: seed Table 1, rectangle to triangle behind a virtual leader on a parabola, over MAVLink and Zenoh
fleet: seed6
duration: 100
start: 1767225605.0        # fleet (Unix) time of t = 0: the SITL's epoch (2026-01-01) + 5 s; fleet up overrides it
origin: {lat: -35.363262, lon: 149.165237, alt: 584}    # ArduPilot SITL's home (CMAC)
tolerance: {l: 0.05, angle: 0.01}   # networked acceptance (issue 4): 20 Hz, 1 % throttle steps, bus latency
defaults:
  d: 1.0
  lambda: [0.6, 0.6]   # the seed's 0.4 flies too (config/scenarios/seed-4.3a); over real links the steady
                       # errors from rounding and latency scale as 1 / lambda^2, and 0.6 keeps them at half the bound
  actuators: {frame: skid, separation: 1.0, thruster: {max_forward: 400, max_reverse: 200, curve: linear}}
daemon: {rate_hz: 20, take_manual: true, arm: true, disarm_on_exit: true, neighbour_timeout_s: 1.0}
zenoh: {mode: peer, lease_s: 2.0, stale_after_s: 0.5, lost_after_s: 3.0}
boats:
  - id: 1
    law: virtual
    trajectory: {kind: parabola, vertex: [40, -16], axis_deg: 0, curvature: 0.01, speed: 1.0, t_vertex: 40}
    zenoh: {listen: [tcp/127.0.0.1:7451]}
  - id: 2
    law: lpsi
    neighbours: [1]
    initial: {slot_offset: [-1.0, 0.0], heading_offset_deg: 10}
    mavlink: tcp:127.0.0.1:5760
    zenoh: {listen: [tcp/127.0.0.1:7452], connect: [tcp/127.0.0.1:7451]}
  - id: 3
    law: ll
    neighbours: [1, 2]
    side: left
    initial: {slot_offset: [0.7, 0.7], heading_offset_deg: -10}
    mavlink: tcp:127.0.0.1:5770
    zenoh: {listen: [tcp/127.0.0.1:7453], connect: [tcp/127.0.0.1:7451, tcp/127.0.0.1:7452]}
  - id: 4
    law: lpsi
    neighbours: [2]
    initial: {slot_offset: [0.0, 1.0], heading_offset_deg: 10}
    mavlink: tcp:127.0.0.1:5780
    zenoh: {listen: [tcp/127.0.0.1:7454], connect: [tcp/127.0.0.1:7452]}
  - id: 5
    law: ll
    neighbours: [3, 4]
    side: left
    initial: {slot_offset: [-0.7, -0.7], heading_offset_deg: -10}
    mavlink: tcp:127.0.0.1:5790
    zenoh: {listen: [tcp/127.0.0.1:7455], connect: [tcp/127.0.0.1:7453, tcp/127.0.0.1:7454]}
  - id: 6
    law: ll
    neighbours: [3, 5]
    side: left
    initial: {slot_offset: [1.0, 0.0], heading_offset_deg: 10}
    mavlink: tcp:127.0.0.1:5800
    zenoh: {listen: [tcp/127.0.0.1:7456], connect: [tcp/127.0.0.1:7453, tcp/127.0.0.1:7455]}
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
