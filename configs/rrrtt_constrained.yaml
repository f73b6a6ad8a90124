# yaml-language-server: $schema=../docs/config.schema.json
# RRRTT planar macro-micro robot, constrained nominal (joint-limit penalty): Freeman (2012) 4.4,
# Table 4.2.
name: rrrtt_constrained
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
  # Penalty of section 4.4 on joints 4 and 5: zero through the central 50 % of the stroke
  # +-0.1 m, quadratic outside, 0.5 at the stroke's ends. The printed gain K = 0.005 does
  # not hold the stroke with this H (the micro joints wander to +-1 m, cost 195, peak 4.3e3);
  # K = 0.25 keeps them within about +-0.14 m and puts the nominal's cost and peak in the
  # thesis's order (Table 4.2: 4314 and 213565).
  gain: 0.25
  penalty:
    joint4: [-0.1, 0.1]
    joint5: [-0.1, 0.1]
  # The text leaves f^-1(x0) open (READING-NOTES 11): the macro elbow reaches (1, 0) with
  # the micro joints centred (q1 = pi/3, q2 = -2 pi/3, q3 = pi/3, q4 = q5 = 0).
  seed: [1.0471975512, -2.0943951024, 1.0471975512, 0.0, 0.0]
optimizer:
  threshold: 500.0
  lead: 0.150
  eps: 0.001
  rho: 3.0
  order_step: 2
  max_order: 8
