"""Gauss collocation of the linear problems on a given surface: the velocity BVP of the
dynamics and the nematic order parameter."""
