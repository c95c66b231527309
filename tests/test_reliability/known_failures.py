"""Fuzz failures in files this branch may not edit: each is "module.function(argument=mutation)".
Remove a line when it is fixed (the slow fuzz run fails on a listed failure that no longer fails).

The 129 failures once listed for jaxkin/spatial.py are fixed (``jaxkin.numerics.real_array``
checks at each function's entry; regression: test_fuzz_table.py::test_spatial_names_bad_arguments).

The 27 once listed for jaxkin/kinematics.py (multi_joint_frame, body_frames) are fixed the same
way; none is left.
"""

KNOWN_FAILURES: set = set()
