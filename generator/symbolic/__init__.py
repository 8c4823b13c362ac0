"""The symbolic method: the chain expanded in 4x4 form into straight-line programs
(:mod:`~generator.symbolic.program`, :mod:`~generator.symbolic.expand`), then
simplified with trigonometric identities, factoring and CSE
(:mod:`~generator.symbolic.simplify`)."""
