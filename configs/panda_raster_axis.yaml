# yaml-language-server: $schema=../docs/config.schema.json
# The Panda (example-robot-data) spray-painting a flat panel: the raster of
# configs/panel_raster.csv (781 points a CAM tool would export, 5 mm apart; made by
# tools/make_raster.py) with the tool axis task. The process fixes the spray direction
# (straight down) but not the rotation about it: m = 5 on 7 joints, so r = 2 (a pose task
# would leave r = 1). The straight runs of the file merge into 12 via points.
name: panda_raster_axis
robot:
  example: panda
task_space: axis
tool_axis: [0.0, 0.0, 1.0]   # panda_hand_tcp's z axis: the spray direction
trajectory:
  file: panel_raster.csv
  speeds: [0.25]
  blend_radius: 0.02
  start_at_rest: true
  end_at_rest: true
planner:
  period: 0.001
optimizer:
  threshold: 20.0
