# expect: FILE: base.initial_state.thet: expected one of 'x', 'y', 'z', 'phi', 'theta', 'psi', 'xdot', 'ydot', 'zdot', 'p', 'q', 'r', got the string 'thet'; did you mean 'theta'?
study: states
base:
  initial_state: {thet: 0.1}
