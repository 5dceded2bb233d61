# expect: FILE:7: duplicate key 'study' (first given on line 6)
# expect: FILE: base.reference.value: must be a finite number (got inf)
# expect: FILE: base.duration: must be greater than 0 (got -1)
# expect: FILE: base.controller.q: expected a number, got the string 'big'
# expect: FILE: matrix.seed[0]: must be at least 0 (got -1)
study: s
study: t
base:
  duration: -1
  reference: {kind: step, value: .inf}
  controller: {kind: mpc, q: 'big'}
matrix:
  seed: [-1]
