# expect: FILE: base.reference.kind: missing (kinds: hover, step, chirp, path3d, circle, figure8, waypoints, spline, file)
study: kinds
base:
  reference: {value: 2.0}
