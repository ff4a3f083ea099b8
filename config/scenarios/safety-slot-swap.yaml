# The safety layer's second adversarial case (issue 11): two boats whose slots swap sides during a shape
# change. Boats 2 and 3 fly 5 m behind the virtual leader, 30 degrees to either side; at t = 10 s the shape
# swaps them over 20 s. Each slot swings on its arc about the leader (profile slots), both through the
# place right behind it at the same instant: without the layer the two hulls meet there.
name: safety-slot-swap
description: two slots that swap sides during a shape change (safety layer, issue 11)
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
  vee:
    2: {l: 5.0, psi_deg: 150}
    3: {l: 5.0, psi_deg: -150}
  swapped:
    2: {l: 5.0, psi_deg: -150}
    3: {l: 5.0, psi_deg: 150}
schedule:
  - {at: 0, shape: vee}
  - {at: 10, shape: swapped, over: 20, profile: slots}
