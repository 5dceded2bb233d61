# expect: FILE: base.controller.angle_bounds[1]: must be greater than 0 (got -1.5)
study: angles
base:
  controller: {kind: mpc, angle_bounds: [3.14, -1.5, 3.14]}
