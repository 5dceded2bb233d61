# expect: DIR/grid_not_whole.yaml: base.duration: duration 1 s is not a whole number of sample times of 0.3 s (duration / sample_time = 3.33333)
# expect: FILE: include[2]: no such study file: DIR/include_missing_target.yaml
study: s
include: [grid_not_whole.yaml, grid_not_whole.yaml, include_missing_target.yaml]
