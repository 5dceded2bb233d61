# expect: FILE: base.plant: unknown plant 'nonlin': linear, nonlinear, rotorpy or {kind: rotorpy, ...}; did you mean 'nonlinear'?
study: plants
base:
  plant: nonlin
