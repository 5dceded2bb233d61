# expect: FILE: base.controller.horizon: expected a whole number, got the number 2.5
study: types
base:
  controller: {kind: mpc, horizon: 2.5}
