"""Numba kernels and the small numpy helpers around them. No I/O, no config."""
