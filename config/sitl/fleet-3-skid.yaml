# Three skid-steered boats in line abreast, 5 m apart, heading North, for usv-sitl.
#   usv-sitl --fleet config/sitl/fleet-3-skid.yaml          (TCP 5760, 5770, 5780)
origin: {lat: -35.363262, lon: 149.165237, alt: 584}
vessel: {m11: 200, m22: 250, m33: 80, d11: 70, d22: 100, d33: 50}
actuators: {frame: skid, separation: 1.0, thruster: {max_forward: 400, max_reverse: 200, curve: linear}}
boats:
  - {id: 1, initial: {x: 0, y: 0, heading_deg: 90}}
  - {id: 2, initial: {x: 5, y: 0, heading_deg: 90}}
  - {id: 3, initial: {x: 10, y: 0, heading_deg: 90}}
