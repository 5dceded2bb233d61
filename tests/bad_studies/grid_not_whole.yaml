# expect: FILE: base.duration: duration 1 s is not a whole number of sample times of 0.3 s (duration / sample_time = 3.33333)
study: grid
base:
  duration: 1.0
  sample_time: 0.3
