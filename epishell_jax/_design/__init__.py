"""Inverse design: Levenberg-Marquardt on steady states with implicit derivatives."""
