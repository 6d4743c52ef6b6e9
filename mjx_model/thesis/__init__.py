"""The thesis's own reduced-order hopper models (chapters 3, 4, 7) as JAX functions and a fast engine."""
