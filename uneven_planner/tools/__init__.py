"""The command line's tools: the work behind ``bench``, ``soak`` and ``predict-pose``.

A layer of its own between the experiments / ROS shells and the command line: ``cli`` imports
these modules (inside its sub-commands), they import the layers below them, and nothing below
imports them or ``cli``. ``soak``'s :class:`~uneven_planner.tools.soak.PlannerHarness` is also
the robot side of the planner node's bad-input and lifecycle tests.
"""
