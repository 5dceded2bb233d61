# expect: FILE:4: tag !!set is not allowed: a study file holds mappings, lists, strings, numbers, true/false and null
study: s
matrix:
  backend: !!set {proxsuite, daqp}
