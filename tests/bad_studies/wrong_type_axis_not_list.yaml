# expect: FILE: matrix.horizon: expected a list, got the number 5
study: types
matrix:
  horizon: 5
