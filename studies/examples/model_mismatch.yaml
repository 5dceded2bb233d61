study: model_mismatch
description: >
  Model mismatch: the plant is a 2 kg quadrotor, the MPC predicts with a model of 1.5, 2.0 or
  2.5 kg (controller.model_parameters), on a climbing circle, with the linear plant and the
  nonlinear one. A lighter model under-estimates the thrust a climb needs, a heavier one
  over-estimates it; the 2.0 kg row is the matched reference.
profile: examples
base:
  duration: 20.0
  parameters: {mass: 2.0}             # the plant (and, unless overridden, the MPC's model)
  reference: {kind: circle, radius: 1.0, rate: 0.5, centre: [-1.0, 0.0, 1.0], climb_rate: 0.05}
matrix:
  controller:
    - {kind: mpc, horizon: 10, model_parameters: {mass: 1.5}, label: model1.5kg}
    - {kind: mpc, horizon: 10, label: matched}
    - {kind: mpc, horizon: 10, model_parameters: {mass: 2.5}, label: model2.5kg}
  plant: [linear, nonlinear]
