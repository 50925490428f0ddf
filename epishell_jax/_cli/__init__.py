"""The command line's pieces: Scene flags, summaries and errors (`epishell_jax.cli`)."""
