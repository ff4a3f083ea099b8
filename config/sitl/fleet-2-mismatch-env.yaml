# Two boats whose truth parameters differ from the seed values a controller assumes (model mismatch),
# one with a rudder, in a current and a wind, with noisy sensors and a lossy, late link.
origin: {lat: 47.3769, lon: 8.5417, alt: 408}
vessel: {m11: 230, m22: 280, m33: 95, d11: 80, d22: 120, d33: 60}
boats:
  - id: 1
    initial: {x: 0, y: 0, heading_deg: 0}
  - id: 2
    initial: {x: 0, y: -10, heading_deg: 0}
    actuators: {frame: rudder, propeller: {max_forward: 500, max_reverse: 150, curve: quadratic},
                rudder_gain: 25, wash_gain: 0.05}
environment:
  seed: 42
  current: {east: 0.2, north: -0.1}
  wind: {speed: 6, from_deg: 270, coeff: 1.5}
  noise: {position_m: 0.3, heading_deg: 1.0}
  latency_s: 0.05
  loss: 0.02
  thruster_tau_s: 0.2
sitl:
  rate_hz: 100
  sysids: {1: 1, 2: 2}
