# expect: FILE:2: tag !!python/object/apply:os.system is not allowed: a study file holds mappings, lists, strings, numbers, true/false and null
study: !!python/object/apply:os.system ['echo hi']
