# expect: FILE: base.controller.horizon: expected a whole number, got the string '1:30'
study: s
base:
  controller: {kind: mpc, horizon: 1:30}
