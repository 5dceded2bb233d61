# expect: FILE: base.controller.q: expected a number, got true
study: s
base:
  controller: {kind: mpc, q: true}
