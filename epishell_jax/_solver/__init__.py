"""Linear algebra and Newton: the block (bordered) solve of multiple shooting, the damped
Newton iteration, stored (exported) kernels."""
