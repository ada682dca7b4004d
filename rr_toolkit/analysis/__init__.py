"""Analyses of runs: recording a run's QPs and exporting them as a test set.

Built on :mod:`rr_toolkit.viz`, :mod:`rr_toolkit.loop` and the layers below.
"""
