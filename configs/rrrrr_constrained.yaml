# yaml-language-server: $schema=../docs/config.schema.json
# RRRRR planar macro-micro robot, constrained nominal (joint-limit penalty): Freeman (2012) ch. 5,
# Table 5.2.
name: rrrrr_constrained
robot:
  urdf: ../urdf/rrrrr.urdf
  tool_frame: tool
task_space: planar
trajectory:
  via:
    - [2.2, -0.3464, 0.0]
    - [0.0, 3.0, 0.0]
    - [2.5, 3.0, 0.0]
    - [0.0, -2.0, 0.0]
    - [2.5, -2.0, 0.0]
    - [0.0, -0.5, 0.0]
    - [2.2, -0.3464, 0.0]
  speeds: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
  blend_radius: 0.075
planner:
  period: 0.001
  Q: [100.0, 100.0, 1.0, 1.0, 1.0]
  # The penalty acts on joints 3 and 4 (the micro links); the text gives its "similar form"
  # but not its stroke (Fig. 5.8 is missing, READING-NOTES 11). A stroke of +-1 rad with
  # K = 1.0 keeps joint 3 to a much smaller range than the unconstrained run and gives
  # joint 4 visible motion, as the text describes.
  gain: 1.0
  penalty:
    joint3: [-1.0, 1.0]
    joint4: [-1.0, 1.0]
  # f^-1(x0) is left open by the text: a seed with the micro links straight, projected onto
  # the first via point.
  seed: [-0.2, 0.3, -0.1, 0.0, 0.0]
optimizer:
  threshold: 500.0
  lead: 0.250   # chapter 5: the lead-in/lead-out time is 0.250
  eps: 0.001
  rho: 3.0
  order_step: 2
  max_order: 8
compensator:
  # Table 6.1: joint angle offsets q1..q5 [rad] and link lengths 1..4 [m]; the tool sits on
  # joint 5's axis, so the fifth link has no length to disturb.
  offset_std: [0.001, 0.001, 0.003, 0.003, 0.003]
  length_std: [0.02, 0.02, 0.002, 0.002, 0.0]
