# expect: FILE: base.reference: waypoint times must increase strictly: points[2] t = 3 follows t = 5
study: waypoints
base:
  reference:
    kind: waypoints
    points: [[0, 0, 0, 1, 0], [5, 1, 0, 1, 0], [3, 2, 0, 1, 0]]
