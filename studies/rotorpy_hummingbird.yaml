study: rotorpy_hummingbird
description: >
  rotorpy's own vehicle, the AscTec Hummingbird (parameters: {vehicle: hummingbird}: 0.5 kg, X
  configuration, arm 0.17 m, its principal inertias, K_f and K_m from rotorpy's k_eta and k_m), flown
  by the MPC whose model is built from the same rotor positions (hover- and trajectory-linearised,
  N = 5, the latter also with Table 1's state weight), on quadstudy's nonlinear model and on rotorpy with aerodynamics and motor lag.
  docs/plants.md has the results.
profile: custom
base:
  parameters: {vehicle: hummingbird}
  may_diverge: true
matrix:
  reference:
    - {kind: step, label: step}
    - {kind: chirp, label: chirp}
    - {kind: path3d, label: path}
  plant: [linear, nonlinear, rotorpy]
  controller:
    - {kind: mpc, label: hover}
    - {kind: mpc, linearization: trajectory, label: trajectory}
    - {kind: mpc, cost: state, velocity_reference: true, linearization: trajectory, label: trajectory_state}
