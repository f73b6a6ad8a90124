# yaml-language-server: $schema=../docs/config.schema.json
# RRRTT planar macro-micro robot, unconstrained nominal (q0' = 0): Freeman (2012) 4.2-4.3,
# Table 4.1.
name: rrrtt_unconstrained
robot:
  urdf: ../urdf/rrrtt.urdf
  tool_frame: tool
task_space: planar
trajectory:
  # (x, y, theta) via points and speeds of section 4.2
  via:
    - [1.0, 0.0, 0.0]
    - [1.0, 1.5, 0.0]
    - [0.1, 1.5, 0.0]
    - [0.1, -0.8, 0.0]
    - [1.0, -0.8, 0.0]
    - [1.0, 0.0, 0.0]
  speeds: [1.0, 1.0, 1.0, 1.0, 1.0]
  blend_radius: 0.075
planner:
  period: 0.001
  Q: [100.0, 100.0, 1.0, 1.0, 1.0]
  gain: 0.0
  # The text leaves f^-1(x0) open (READING-NOTES 11): the macro elbow reaches (1, 0) with
  # the micro joints centred (q1 = pi/3, q2 = -2 pi/3, q3 = pi/3, q4 = q5 = 0).
  seed: [1.0471975512, -2.0943951024, 1.0471975512, 0.0, 0.0]
optimizer:
  # The thesis's threshold is 500; this nominal's corners peak lower (about 430, its
  # blends are gentler than the thesis's), so 200 is used to find the four corners.
  threshold: 200.0
  lead: 0.150
  eps: 0.001
  rho: 3.0
  order_step: 2
  max_order: 8
