# expect: FILE: base.reference.value: expected a number, got the string 'nan'
study: s
base:
  reference: {kind: step, value: 'nan'}
