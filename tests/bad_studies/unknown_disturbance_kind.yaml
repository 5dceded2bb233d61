# expect: FILE: base.disturbances[0].kind: unknown kind 'gust' (kinds: pulse, step, sine, impulse)
study: disturbances
base:
  disturbances: [{kind: gust, magnitude: 1.0}]
