format: surveillance-world/1
name: team-pillars
description: >
  Four 2x2 pillars in a 7x7 hall: aisles between them, each a loop around a pillar. One
  drone meets neither GF p1 nor G p6; two drones meet both, and G p2.
spec: "GF p1"
map: |
  .......
  .##.##.
  .##.##.
  .......
  .##.##.
  .##.##.
  ......T
team:
  drones:
    - {name: d1, start: [0, 0]}
    - {name: d2, start: [6, 0]}
  collisions: false
target: {speed: 1, may_stay: false}
sensor: {range: null}
