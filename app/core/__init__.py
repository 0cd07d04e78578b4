"""The base layer: what every other layer may import and which imports nothing of the project.

* :mod:`app.core.clock`: the clocks (simulated and real) every step reads time from.
* :mod:`app.core.fields`: the table format that settings ranges and choices are defined in
  once, and from which validation, API schemas, CLI options and dashboard widgets derive.
* :mod:`app.core.signals`: types the learning and control layers both use.
* :mod:`app.core.paths`: output folders checked before any work starts.
* :mod:`app.core.datafiles`: data files chosen by built-in name or by path (layouts, user profiles).

Layers, lowest first (a module imports only from its own layer or lower ones; the test
``tests/test_layers.py`` checks it): ``core``; ``learning``, ``control``, ``tasks``,
``arms``, ``inputs``, ``emulators``; ``session``; ``experiment``; ``live``; ``cli``.
"""
