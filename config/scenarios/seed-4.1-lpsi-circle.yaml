# Seed Sec. 4.1 (Fig. 4-6): vehicle 2 holds l12 = 2 m, psi12 = pi/2 to a virtual vehicle 1 that moves on
# a circle of radius 15 m at 9.42 m/s with its heading tangent to the path (seed Eq. 15).
name: seed-4.1-lpsi-circle
description: l-psi follower of a virtual leader on a circle (seed Sec. 4.1)
duration: 40
defaults:
  d: 1.0
  lambda: [0.4, 0.4]
  # at 9.42 m/s the seed's boat asks up to 3.3 kN and 2.6 kN m (usvctl sim of this file): thrusters of
  # 4 kN each way, 2 m apart, deliver that without saturating, so the laws act as the seed assumes
  actuators: {frame: skid, separation: 2.0, thruster: {max_forward: 4000, max_reverse: 4000}}
boats:
  - id: 1
    law: virtual
    trajectory: {kind: circle, center: [0, 0], radius: 15, speed: 9.42, phase_deg: -90}
  - id: 2
    law: lpsi
    neighbours: [1]
    initial: {x: -5, y: -20, heading_deg: 0, u: 5}
shapes:
  follow: {2: {l: 2.0, psi_deg: 90}}
schedule:
  - {at: 0, shape: follow}
check:
  min_separation: 1.0   # the seed holds l = 2 m to p, 1 m ahead of a centre that drifts 49 deg: centres 1.5 m apart
