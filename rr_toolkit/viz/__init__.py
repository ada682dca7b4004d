"""What people look at: figures, animations, HTML reports and the tables of study reports.

Built on :mod:`rr_toolkit.loop` and the layers below it.
"""
