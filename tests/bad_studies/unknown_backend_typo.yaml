# expect: FILE: base.controller.backend: expected one of 'proxsuite', 'cvxpy', 'daqp', got the string 'proxsuit'; did you mean 'proxsuite'?
study: backends
base:
  controller: {kind: mpc, backend: proxsuit}
