"""The bottom layer: errors, argument checks, resource limits, compiled kernels, output files.

Nothing here imports another rr_toolkit layer.
"""
