# expect: FILE: base.duration: duration / sample_time = 1e+08 exceeds 1000000 samples
study: long
base:
  duration: 100000.0
  sample_time: 0.001
