# expect: FILE: base.horizon: unknown key ('horizon' is a key of matrix, base.controller (kind 'mpc')); valid here: controller, disturbances, divergence_limit, duration, initial_state, may_diverge, noise, parameters, plant, reference, sample_time, seed, tracking_limit
# expect: FILE: base.q: unknown key ('q' is a key of base.controller (kind 'mpc')); valid here: controller, disturbances, divergence_limit, duration, initial_state, may_diverge, noise, parameters, plant, reference, sample_time, seed, tracking_limit
study: s
base:
  horizon: 5
  q: 3
