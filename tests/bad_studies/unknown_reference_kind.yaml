# expect: FILE: base.reference: Input tag 'stpe' found using 'kind' does not match any of the expected tags: 'hover', 'step', 'chirp', 'path3d', 'circle', 'figure8', 'waypoints', 'spline', 'file'; did you mean 'step'?
study: references
base:
  reference: {kind: stpe}
