# yaml-language-server: $schema=../docs/config.schema.json
# Franka Panda (example-robot-data) following a blended rectangle with a fixed tool
# orientation: a full pose task (m = 6) on 7 joints, so r = 1. Beyond the thesis: a real
# cell starts and ends at rest, so the speed ramps up on the first segment and down on the
# last one.
name: panda_pose
robot:
  example: panda
  tool_frame: panda_hand_tcp
task_space: pose
trajectory:
  orientation: rpy          # x, y, z [m], roll, pitch, yaw [rad]
  via:                      # tool pointing down (roll = pi) over a 0.25 m x 0.4 m rectangle
    - [0.35, -0.20, 0.40, 3.14159265, 0.0, 0.0]
    - [0.60, -0.20, 0.40, 3.14159265, 0.0, 0.0]
    - [0.60, 0.20, 0.40, 3.14159265, 0.0, 0.0]
    - [0.35, 0.20, 0.40, 3.14159265, 0.0, 0.0]
    - [0.35, -0.20, 0.40, 3.14159265, 0.0, 0.0]
  speeds: [0.2, 0.2, 0.2, 0.2]
  blend_radius: 0.03
  start_at_rest: true
  end_at_rest: true
planner:
  period: 0.001
  Q: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  gain: 0.0
  # the usual "ready" pose of the panda, projected onto the first via point
  seed: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
optimizer:
  threshold: 20.0           # above the straight parts, below the corners (see the run summary)
  lead: 0.150
