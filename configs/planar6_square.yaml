# yaml-language-server: $schema=../docs/config.schema.json
# A planar six-joint arm with a telescoping link (urdf/planar6.urdf; not a thesis robot) on
# a blended square whose tool heading turns at every corner: a planar task (m = 3) on six
# joints, so r = 3. No seed: the start is the pose on the first via point nearest the
# middle of every stroke inside the joint limits. The path starts and ends at rest.
name: planar6_square
robot:
  urdf: ../urdf/planar6.urdf
  tool_frame: tool
task_space: planar
trajectory:
  via:
    - [1.0, 0.0, 0.0]
    - [1.4, 0.0, 0.3]
    - [1.4, 0.5, 0.6]
    - [1.0, 0.5, 0.3]
    - [1.0, 0.0, 0.0]
  speeds: [0.4, 0.4, 0.4, 0.4]
  blend_radius: 0.05
  start_at_rest: true
  end_at_rest: true
planner:
  period: 0.001
  # macro-micro weighting: the base, shoulder and telescope carry the most mass
  Q: [10.0, 10.0, 10.0, 1.0, 1.0, 1.0]
optimizer:
  threshold: 50.0
  lead: 0.150
