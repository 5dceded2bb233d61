# expect: FILE: base.controller.horizon: expected a whole number, got the string 'yes'
study: s
base:
  controller: {kind: mpc, horizon: yes}
