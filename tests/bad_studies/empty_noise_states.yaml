# expect: FILE: base.noise.states: expected at least 1 entry, got 0
study: noise
base:
  noise: {std: 0.01, states: []}
