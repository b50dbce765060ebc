"""Scenario suites: concrete test cases (``case``), run on the AV side of the highway episode
(``runtime``); the critical-scenario families and their grids (``critical``)."""
