"""Reproduction of the paper's figure panels (`reproduce`, `epishell reproduce`)."""
