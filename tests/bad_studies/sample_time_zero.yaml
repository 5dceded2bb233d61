# expect: FILE: base.sample_time: must be greater than 0 (got 0)
study: ts
base:
  sample_time: 0
