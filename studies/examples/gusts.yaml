study: gusts
description: >
  Gust rejection: the MPC (N = 10, the paper's weight q = 1e3 and a stiffer q = 1e4) holds a 2 kg
  quadrotor at (0, 0, 1) while forces it does not know act on it: no wind, a sine gust along x
  (0.5 Hz, 10 % of the weight, from t = 2 s), a steady 1 N wind along y from t = 5 s, and both at
  once. (Without active constraints the horizon would not matter here: with the DARE terminal cost
  the unconstrained MPC is the LQR at any N.)
profile: examples
base:
  duration: 20.0
  parameters: {mass: 2.0}
  initial_state: {z: 1.0}             # start at the hover point
  reference: {kind: hover, position: [0.0, 0.0, 1.0]}
matrix:
  controller:
    - {kind: mpc, horizon: 10, label: q1e3}
    - {kind: mpc, horizon: 10, q: 1.0e4, label: q1e4}
  disturbance:
    - {label: calm, forces: []}
    - label: sine_gust
      forces:
        - {kind: sine, direction: x, magnitude: 0.1, units: weight, frequency: 0.5, start: 2.0}
    - label: steady_wind
      forces:
        - {kind: step, direction: y, magnitude: 1.0, start: 5.0}          # newtons (units: newton)
    - label: gust_and_wind
      forces:
        - {kind: sine, direction: x, magnitude: 0.1, units: weight, frequency: 0.5, start: 2.0}
        - {kind: step, direction: y, magnitude: 1.0, start: 5.0}
