"""The suite's bottom layer: names, errors, seeds, configs, run records, graphics checks.

It imports nothing else of the suite (``tests/test_layers.py`` enforces the order
core < tasks < baselines < the rest of ``benchmark``: runner, commands, evaluation, tables).
``registry.load_builtins`` imports the task and agent packages by name at run time, which
is how a registry is filled, not a dependency of the code.
"""
