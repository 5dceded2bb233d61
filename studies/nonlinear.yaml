study: nonlinear
description: >
  Does it fly? The paper's 3-D path (eqs. 6.2-6.4) on the linear plant (the MPC's own model, the
  paper's setting) and on the nonlinear model (plant: nonlinear), at N = 5 and 10 and at m = 20 and
  2 kg, with the hover-linearised MPC (the paper's) and the trajectory-linearised one (the nonlinear
  model linearised along the previous plan at every step, controllers/mpc/ltv.py). Both MPCs in two
  weightings: the paper's output cost (Q_s = C'(1e3 I_4)C, zero velocity references) and Table 1's
  state weight Q = 1e3 I_12 with the path's analytic velocities as references. The path asks for
  more thrust than the rotors give (2 g) from t = 18.53 s (validate says so). On the nonlinear plant
  a position error beyond 5 m stops a case as lost (tracking_limit); lost and diverged cases are
  findings of this study. docs/nonlinear.md has the results.
profile: custom
base:
  reference: {kind: path3d}
  may_diverge: true
matrix:
  plant: [linear, nonlinear]
  parameters:
    - {label: m20, mass: 20.0}
    - {label: m2, mass: 2.0}
  horizon: [5, 10]
  controller:
    - {kind: mpc, label: hover}
    - {kind: mpc, linearization: trajectory, label: trajectory}
    - {kind: mpc, cost: state, velocity_reference: true, label: hover_state}
    - {kind: mpc, cost: state, velocity_reference: true, linearization: trajectory, label: trajectory_state}
