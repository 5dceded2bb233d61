study: horizon_weight_grid
description: >
  A horizon x weight grid on the figure-eight: N = 5, 10, 20 crossed with the output weight
  q = 1e2, 1e3 (the paper's), 1e4 (R = I). `quadstudy report --pivot horizon,controller
  --metric rmse_norm` gives the table.
profile: examples
base:
  duration: 20.0
  sample_time: 0.1
  parameters: {mass: 2.0}
  reference: {kind: figure8, x_amplitude: 2.0, y_amplitude: 1.0, rate: 0.5, height: 1.0}
matrix:
  controller:
    - {kind: mpc, q: 1.0e2, label: q1e2}
    - {kind: mpc, q: 1.0e3, label: q1e3}
    - {kind: mpc, q: 1.0e4, label: q1e4}
  horizon: [5, 10, 20]
