# expect: FILE: base.parameters.mass: must be at most 1e+09 (got 1e+308)
study: huge
base:
  parameters: {mass: 1.0e+308}
