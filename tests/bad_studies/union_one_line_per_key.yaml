# expect: FILE: base.controller.input_bound: expected a number or 'hover', got a mapping
# expect: FILE: base.disturbances[0].direction: expected one of 'x', 'y', 'z' or a list, got the string 'w'
study: s
base:
  controller: {kind: mpc, input_bound: {a: 1}}
  disturbances: [{kind: step, direction: w, magnitude: 1}]
