# expect: FILE: matrix.controller[1].kind: unknown kind 'lqr' (kinds: mpc, pid)
study: controllers
matrix:
  controller: [{kind: mpc}, {kind: lqr}]
