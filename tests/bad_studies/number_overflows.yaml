# expect: FILE: matrix.reference[1].value: must be a finite number (got inf)
study: s
matrix:
  reference: [{kind: step, label: a}, {kind: step, label: bad, value: 1.0e400}, {kind: step, label: c}]
