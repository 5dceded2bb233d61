study: backend_comparison
description: >
  The same MPC cases on every QP backend: the 3-D path of eqs. 6.2-6.4 at N = 5 and N = 20, solved
  by proxsuite (the default), daqp (pip install 'quadstudy[daqp]') and cvxpy (Clarabel). Every
  backend's answer is the verified optimum, so the tracking columns agree to round-off and the
  solve-time columns say what each one costs on this machine.
profile: examples
base:
  reference: {kind: path3d}
  controller: {kind: mpc}
matrix:
  backend: [proxsuite, daqp, cvxpy]
  horizon: [5, 20]
