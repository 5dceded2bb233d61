# expect: FILE: base.reference.kind: unknown kind 'stpe'; did you mean 'step'? (kinds: hover, step, chirp, path3d, circle, figure8, waypoints, spline, file)
study: references
base:
  reference: {kind: stpe}
