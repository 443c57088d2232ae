"""Shared pytest setup: float64 JAX on the CPU, as the core expects."""

import os

os.environ.setdefault('JAX_PLATFORMS', 'cpu')
os.environ.setdefault('JAX_ENABLE_X64', '1')
