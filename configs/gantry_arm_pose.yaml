# yaml-language-server: $schema=../docs/config.schema.json
# A UR5-type arm hanging from a three-axis gantry (urdf/gantry_arm.urdf; not a thesis robot)
# following a blended rectangle on a tilted plane with the tool pointing down: a pose task
# (m = 6) on nine joints, so r = 3, the macro-micro cell of Fig. 1.2 in SE(3). No seed: the
# start is found inside the joint limits. The path starts and ends at rest.
name: gantry_arm_pose
robot:
  urdf: ../urdf/gantry_arm.urdf
  tool_frame: tool
task_space: pose
trajectory:
  orientation: rpy          # x, y, z [m], roll, pitch, yaw [rad]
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
  # the stage axes are heavy (macro), the arm joints light (micro)
  Q: {"stage_*": 20.0}           # the stage heavy (macro), the arm joints 1 (micro)
  # The least-norm motion lets the stage drift until an axis meets its stop (the nominal
  # is then held there, and jerks when it arrives), and lets wrist 2 pass 0, where the
  # UR wrist is singular: the penalty of section 4.4 keeps each stage axis in the middle
  # of its stroke and wrist 2 between -2.6 and -0.6 rad (away from 0 and -pi).
  gain: 1.0
  penalty:
    stage_x_joint: [0.0, 1.2]
    stage_y_joint: [-0.4, 0.4]
    stage_z_joint: [-0.3, 0.3]
    wrist_2_joint: [-2.6, -0.6]
optimizer:
  threshold: 20.0
  lead: 0.150
