# expect: FILE: matrix.seed[0]: must be at least 0 (got -1)
study: seeds
matrix:
  seed: [-1, 2]
