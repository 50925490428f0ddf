"""Linear stability of steady shapes (the linearised shape dynamics)."""
