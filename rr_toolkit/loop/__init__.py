"""The closed loop: controller, adaptation, plants, servos, trajectories, scenarios, simulator.

Built on :mod:`rr_toolkit.qp`, :mod:`rr_toolkit.model` and :mod:`rr_toolkit.core`.
"""
