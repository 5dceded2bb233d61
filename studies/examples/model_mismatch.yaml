study: model_mismatch
description: >
  Model mismatch: the plant is a 2 kg quadrotor, the MPC predicts with a model of 1.5, 2.0 or
  2.5 kg (controller.model_parameters), on a climbing circle, with the linear plant and the
  nonlinear one. A lighter model under-estimates the thrust a climb needs, a heavier one
  over-estimates it; the 2.0 kg row is the matched reference. Every row has the same rotor bound,
  input_bound 4.905 N = 2 kg * 9.81 m/s^2 / 4 (the plant's hover share): "hover" would be m g / 4 of
  each MPC's model mass, and the rows would differ in their bounds as well as their models.
profile: examples
base:
  duration: 20.0
  parameters: {mass: 2.0}             # the plant (and, unless overridden, the MPC's model)
  reference: {kind: circle, radius: 1.0, rate: 0.5, centre: [-1.0, 0.0, 1.0], climb_rate: 0.05}
matrix:
  controller:                         # an entry replaces the whole controller: each states the plant's bound
    - {kind: mpc, horizon: 10, model_parameters: {mass: 1.5}, input_bound: 4.905, label: model1.5kg}
    - {kind: mpc, horizon: 10, input_bound: 4.905, label: matched}
    - {kind: mpc, horizon: 10, model_parameters: {mass: 2.5}, input_bound: 4.905, label: model2.5kg}
  plant: [linear, nonlinear]
