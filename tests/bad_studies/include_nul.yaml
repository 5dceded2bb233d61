# expect: FILE: include[0]: the path contains a NUL character
study: s
include: ["a\0b.yaml"]
