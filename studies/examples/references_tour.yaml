study: references_tour
description: >
  Every trajectory reference beside the paper's, tracked by the same MPC (N = 10, 2 kg): a climbing
  circle, a figure-eight, a cubic spline through five waypoints, and a recorded trajectory read
  from lemniscate.csv (t, x, y, z, psi every 0.25 s, beside this file) with cubic interpolation.
profile: examples
base:
  duration: 20.0
  parameters: {mass: 2.0}
  controller: {kind: mpc, horizon: 10}
matrix:
  reference:
    - {kind: circle, radius: 1.5, rate: 0.4, centre: [-1.5, 0.0, 1.0], climb_rate: 0.02, label: circle}
    - {kind: figure8, x_amplitude: 2.0, y_amplitude: 1.0, rate: 0.4, height: 1.0, label: figure8}
    - kind: spline
      label: spline
      points:            # [t (s), x, y, z (m), psi (rad)]
        - [0.0, 0.0, 0.0, 0.0, 0.0]
        - [4.0, 1.0, 0.0, 1.0, 0.0]
        - [8.0, 1.0, 1.0, 1.5, 0.5]
        - [12.0, 0.0, 1.0, 1.5, 1.0]
        - [16.0, 0.0, 0.0, 1.0, 0.0]
    - {kind: file, path: lemniscate.csv, interpolation: cubic, label: recorded}
