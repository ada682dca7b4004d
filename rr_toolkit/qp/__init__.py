"""The velocity-level QP (2.10): problem, result, solver contract and registry, kernels.

Built on :mod:`rr_toolkit.model` and :mod:`rr_toolkit.core`; solvers are found by the registry.
"""
