# yaml-language-server: $schema=../docs/config.schema.json
# A UR5 (example-robot-data) on a linear rail spray-painting the same panel as
# panda_raster_axis.yaml (configs/panel_raster.csv) with the tool axis task. The rail is a
# built-in stage: one prismatic axis along the world's y, carrying the arm's base; the robot
# is the two models composed by Pinocchio (robot.mount). 7 joints, m = 5, so r = 2. The rail
# is heavy: its weight in Q is 20, the thesis's macro-micro idea (100 against 1 for RRRTT).
name: rail_raster_axis
robot:
  example: ur5
  tool_frame: tool0
  mount:
    stage:
      axes: [y]
      lower: [-0.8]
      upper: [0.8]
      velocity: [0.5]
    xyz: [0.0, 0.0, 0.0]
task_space: axis
tool_axis: [0.0, 0.0, 1.0]   # tool0's z axis: the spray direction
trajectory:
  file: panel_raster.csv
  speeds: [0.25]
  blend_radius: 0.02
  start_at_rest: true
  end_at_rest: true
planner:
  period: 0.001
  Q: {stage_y: 20.0}             # the rail heavy (macro), the arm joints 1 (micro)
optimizer:
  threshold: 20.0
