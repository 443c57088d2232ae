"""Bi-level trajectory optimisation on uneven terrain for a four-wheeled robot (Husky)."""

__version__ = '0.1.0'
