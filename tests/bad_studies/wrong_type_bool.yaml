# expect: FILE: base.may_diverge: expected true or false, got the string 'sometimes'
study: types
base:
  may_diverge: sometimes
