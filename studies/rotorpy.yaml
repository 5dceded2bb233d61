study: rotorpy
description: >
  The paper's step, chirp and 3-D path on three plants: the linear model (the MPC's own, the paper's
  setting), quadstudy's nonlinear model, and rotorpy's Multirotor with its aerodynamics (frame drag,
  rotor drag, induced inflow, translational lift) and first-order motor lag on (plant: rotorpy,
  Hummingbird coefficients; vehicle/plant_specs.py), a simulator no one here wrote. Controllers: the
  hover-linearised MPC (the paper's, N = 5), the trajectory-linearised MPC (N = 5; with the paper's
  output cost, and with Table 1's state weight and analytic velocity references) and the position
  PID (loops: position, discrete: rotorpy holds each input over the sample). Table 1's vehicle at
  m = 20 and 2 kg. docs/plants.md has the results.
profile: custom
base:
  may_diverge: true
matrix:
  reference:
    - {kind: step, label: step}
    - {kind: chirp, label: chirp}
    - {kind: path3d, label: path}
  plant: [linear, nonlinear, rotorpy]
  parameters:
    - {label: m20, mass: 20.0}
    - {label: m2, mass: 2.0}
  controller:
    - {kind: mpc, label: hover}
    - {kind: mpc, linearization: trajectory, label: trajectory}
    - {kind: mpc, cost: state, velocity_reference: true, linearization: trajectory, label: trajectory_state}
    - {kind: pid, loops: position, mode: discrete, label: pid_position}
