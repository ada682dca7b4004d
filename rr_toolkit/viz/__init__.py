"""What people look at: figures, animations, HTML reports and the tables of study reports.

The figures: :mod:`~rr_toolkit.viz.run_figure` (one run, the chapter's panels; drawn by a
second process under ``simulate --plot``: :mod:`~rr_toolkit.viz.figure_process`),
:mod:`~rr_toolkit.viz.comparison_figure` (every controller on one scenario),
:mod:`~rr_toolkit.viz.solver_figure` (the solver comparison), all in the style of
:mod:`~rr_toolkit.viz.figure_style`.  Built on :mod:`rr_toolkit.loop` and the layers below it.
"""
