# expect: FILE: base.parameters.mass: must be greater than 0 (got -2)
study: mass
base:
  parameters: {mass: -2}
