study: figure8_monte_carlo
description: >
  A figure-eight (x = 2 sin(0.5 t), y = sin(t), z = 1 m) flown by the MPC (N = 10) of a 2 kg
  quadrotor whose measured position and heading carry Gaussian noise (std 0.02 m and rad), over ten
  noise seeds: how much does the tracking error vary with the noise? The seeds' cases differ only by
  seed, so `quadstudy report --pivot controller,reference --metric rmse_norm` aggregates them
  (mean, std, min, max, count).
profile: examples
base:
  duration: 20.0
  sample_time: 0.1
  parameters: {mass: 2.0}
  reference: {kind: figure8, x_amplitude: 2.0, y_amplitude: 1.0, rate: 0.5, height: 1.0}
  controller: {kind: mpc, horizon: 10}
  noise: {std: 0.02, states: [x, y, z, psi]}
matrix:
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
