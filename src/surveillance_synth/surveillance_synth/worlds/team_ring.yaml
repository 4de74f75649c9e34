format: surveillance-world/1
name: team-ring
description: >
  A loop around an obstacle block (7x7, a 3x3 block in the middle, corridors two cells
  wide). One drone cannot know the target's cell infinitely often (GF p1): the target
  keeps to the far side of the block. Two drones at opposite corners can. Export one
  drone's game with `export team_ring.yaml --drones d1`.
spec: "GF p1"
map: |
  .......
  .......
  ..###..
  ..###..
  ..###..
  .......
  ......T
team:
  drones:
    - {name: d1, start: [0, 0]}
    - {name: d2, start: [6, 0]}
  collisions: false
target: {speed: 1, may_stay: false}
sensor: {range: null}
