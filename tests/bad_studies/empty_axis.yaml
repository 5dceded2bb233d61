# expect: FILE: matrix.horizon: expected at least 1 entry, got 0
study: empty
matrix:
  horizon: []
