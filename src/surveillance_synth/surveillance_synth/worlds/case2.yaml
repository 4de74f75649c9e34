format: surveillance-world/1
name: case2-15x20
description: >
  The paper's second case study (Section VI-B, the Gazebo world of buildings). The
  paper's layout is lost; this one is ours: a 15x20 city district whose buildings (#)
  leave one east-west avenue (row 7), four north-south streets and a few dead-end
  alleys. A drone (the agent, A) with full line of sight (no range) moves up to 2
  cells per step, the target (T) 1; both may stay. The target visits its own goal (g,
  target label goal_t) infinitely often, which the agent may assume; the agent keeps
  its uncertainty at most 30 cells and visits its goal G infinitely often. The
  partition p6 cuts the district into 2 x 3 parts; CEGAR refines it as needed.
spec: "GF goal_t -> G p30 & GF goal"
map: |
  G#####.######T#####.
  .#####.######.#####.
  ...###.######.#####.
  .#####.######.###...
  .#####.######.#####.
  .#####...####.#####.
  .#####.######.#####.
  .........A..........
  .#####.######.#####.
  .#####.####...#####.
  .#####.######.#####.
  ....##.######.#####.
  .#####.######.#####.
  .#####.######.#####.
  .#####.######.#####g
legend:
  G: {agent: [goal]}
  g: {target: [goal_t]}
agent: {speed: 2, may_stay: true}
target: {speed: 1, may_stay: true}
sensor: {range: null}
partitions:
  p6: |
    a#####a######b#####c
    a#####a######b#####c
    aaa###a######b#####c
    a#####a######b###ccc
    a#####a######b#####c
    a#####aaa####b#####c
    a#####a######b#####c
    dddddddeeeeeeeffffff
    d#####d######e#####f
    d#####d####eee#####f
    d#####d######e#####f
    dddd##d######e#####f
    d#####d######e#####f
    d#####d######e#####f
    d#####d######e#####f
