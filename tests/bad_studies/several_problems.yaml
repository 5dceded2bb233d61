# expect: FILE: base.duration: must be greater than 0 (got -1)
# expect: FILE: base.controller.q: must be greater than 0 (got 0)
# expect: FILE: matrix.seed[0]: must be at least 0 (got -3)
study: several
base:
  duration: -1
  controller: {kind: mpc, q: 0}
matrix:
  seed: [-3]
