format: surveillance-world/1
name: team-rooms
description: >
  Two rooms joined by a door (5x9, a wall with one opening). One drone meets GF p1 and
  G p6 but not G p4; two drones meet G p4, one watching each room's side.
spec: "G p4"
map: |
  ....#....
  ....#....
  .........
  ....#....
  ....#...T
team:
  drones:
    - {name: d1, start: [0, 0]}
    - {name: d2, start: [4, 0]}
  collisions: false
target: {speed: 1, may_stay: false}
sensor: {range: null}
