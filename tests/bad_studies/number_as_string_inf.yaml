# expect: FILE: base.controller.q: expected a number, got the string 'inf'
study: s
base:
  controller: {kind: mpc, q: 'inf'}
