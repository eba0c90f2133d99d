"""Layer 1: pure functions on arrays. No state, no I/O, no plotting.

SI units throughout (m, s, rad); image quantities are in pixels (px), marked ``_px`` where ambiguous.
"""
