# yaml-language-server: $schema=../docs/config.schema.json
# The macro-micro cell of Freeman (2012) Fig. 1.2 in SE(3): a UR5 (example-robot-data)
# hanging from a three-axis stage (built in: prismatic x, y, z, composed with the arm by
# Pinocchio), following a blended rectangle on a tilted plane with the tool pointing down:
# a pose task on 9 joints, r = 3. The stage is the slow, heavy macro robot (Q 20), the arm
# the light micro robot (Q 1).
name: cell_stage_pose
robot:
  example: ur5
  tool_frame: tool0
  mount:
    stage:
      axes: [x, y, z]
      lower: [0.0, -0.4, -0.3]
      upper: [1.2, 0.4, 0.3]
      velocity: [0.5, 0.5, 0.3]
    xyz: [0.0, 0.0, 1.5]            # the arm's base 1.5 m above the floor...
    rpy: [3.14159265, 0.0, 0.0]     # ...hanging, its z axis down
task_space: pose
trajectory:
  orientation: rpy
  via:
    - [0.60, -0.30, 0.50, 3.14159265, 0.0, 0.0]
    - [1.10, -0.30, 0.50, 3.14159265, 0.0, 0.0]
    - [1.10, 0.30, 0.60, 3.14159265, 0.0, 0.0]
    - [0.60, 0.30, 0.60, 3.14159265, 0.0, 0.0]
    - [0.60, -0.30, 0.50, 3.14159265, 0.0, 0.0]
  speeds: [0.25, 0.25, 0.25, 0.25]
  blend_radius: 0.04
  start_at_rest: true
  end_at_rest: true
planner:
  period: 0.001
  Q: {"stage_*": 20.0}           # the stage heavy (macro), the arm joints 1 (micro)
  # keep the stage in the middle of its strokes and the UR wrist 2 off its singularities
  gain: 1.0
  penalty:
    stage_x: [0.0, 1.2]
    stage_y: [-0.4, 0.4]
    stage_z: [-0.3, 0.3]
    wrist_2_joint: [-2.6, -0.6]
optimizer:
  threshold: 20.0
