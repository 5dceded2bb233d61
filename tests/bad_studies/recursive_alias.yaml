# expect: FILE:3: alias *a is inside the node it names (a recursive alias)
study: s
description: &a [*a]
