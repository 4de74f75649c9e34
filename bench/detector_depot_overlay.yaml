# The depot overlay of bench/team.md, for scripts/bench_detector.py (sensor.misses is set
# by the script). The map is nav2_bringup/maps/depot.yaml of ros-navigation/navigation2.
format: surveillance-overlay/1
name: depot
agent: {start: [1.5, 1.5], speed: 1, may_stay: false}
target: {start: [28.5, 13.5], speed: 1, may_stay: true}
sensor: {range: null}
labels: {goal: [[15.5, 7.5]]}
