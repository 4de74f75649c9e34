format: surveillance-world/1
name: case1-10x15
description: >
  The paper's first case study (Section VI-A): a 10x15 grid world; the agent moves up to
  3 cells per step, the target 1, both may stay; line of sight with a range of 5 cells;
  the agent must visit its goal G infinitely often and know the target's location
  exactly infinitely often. The target may not enter the goal cell. Layout, starts, goal
  and the 7-block partition come from shared/examples/case1_10x15.json (decoded from the
  authors' figure); the 12-block partition there is a plausible refinement of the 7.
spec: "GF p1 & GF goal"
map: |
  G..#......#....
  ...#......#....
  ...#......#....
  ..........#....
  ......#######..
  ...............
  ..########..###
  .......#..TA...
  .......#.......
  .......#.......
legend:
  G: {agent: [goal], target_may_not_enter: true}
agent: {speed: 3, may_stay: true}
target: {speed: 1, may_stay: true}
sensor: {range: 5}
partitions:
  p7: |
    aaa#dddddd#gggg
    aaa#dddddd#gggg
    aaa#dddddd#gggg
    aaaadddddd#gggg
    bbbbbb#######gg
    bbbbbbeeeeeeeee
    cc########ff###
    ccccccc#fffffff
    ccccccc#fffffff
    ccccccc#fffffff
  p12: |
    aaa#fffggg#kkkk
    aaa#fffggg#kkkk
    bbb#fffggg#llll
    bbbbfffggg#llll
    cccccc#######ll
    cccccchhhhhhhhh
    dd########ii###
    dddeeee#iiijjjj
    dddeeee#iiijjjj
    dddeeee#iiijjjj
