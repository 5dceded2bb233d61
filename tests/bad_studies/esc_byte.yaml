# expect: FILE:2: invalid YAML: character U+001B is not allowed (control characters other than tab and line breaks)
study: s[31m
