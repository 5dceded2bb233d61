# expect: FILE: study: missing (required)
base:
  duration: 2.0
