# expect: FILE: matrix.backend[1]: expected one of 'proxsuite', 'cvxpy', 'daqp', got the string 'gurobi'
study: backends
matrix:
  backend: [proxsuite, gurobi]
