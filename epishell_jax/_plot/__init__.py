"""The modules of `epishell_jax.plot` (one kind of figure each)."""
