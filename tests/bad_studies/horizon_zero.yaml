# expect: FILE: matrix.horizon[1]: must be greater than 0 (got 0)
study: horizon
matrix:
  horizon: [5, 0]
