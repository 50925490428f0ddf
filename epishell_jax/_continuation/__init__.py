"""Continuation: options, the pseudo-arclength corrector, the batched lane driver, events,
`Branch`, `continue_branch`, `Diagram` and `phase_diagram`."""
