"""The condensed-QP MPC of SPEC section 2: condensing, the controller, its soft fallback."""
