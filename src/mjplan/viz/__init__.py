"""Viewers: figures (matplotlib) and the meshcat replay, in the ``viz`` extra.

Nothing here is imported by ``import mjplan``; each module imports its library itself.
"""
