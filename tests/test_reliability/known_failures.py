"""Fuzz failures in files this branch may not edit: each is "module.function(argument=mutation)".
Remove a line when it is fixed (the slow fuzz run fails on a listed failure that no longer fails).

Empty: the 129 failures once listed here (jaxkin/spatial.py: TypeError/IndexError from inside
JAX, wrong shapes silently accepted) are fixed by ``jaxkin.numerics.real_array`` checks at each
function's entry (regression: test_fuzz_table.py::test_spatial_names_bad_arguments).
"""

KNOWN_FAILURES: set = set()
