format: surveillance-world/1
name: paper-5x5
description: >
  The paper's Figure 1: a 5x5 grid with obstacles at cells 11, 12 and 13, the agent at
  cell 4 and the target at cell 18; one 4-connected step per move for both, no staying;
  line of sight between cell centres, blocked by any obstacle cell the segment touches.
map: |
  ....A
  .....
  .###.
  ...T.
  .....
agent: {speed: 1, may_stay: false}
target: {speed: 1, may_stay: false}
sensor: {range: null}
partitions:
  rows: |      # Example 5: one block per row
    aaaaa
    bbbbb
    c###c
    ddddd
    eeeee
  columns: |   # Example 7: the first two columns, and the other three
    aabbb
    aabbb
    a###b
    aabbb
    aabbb
