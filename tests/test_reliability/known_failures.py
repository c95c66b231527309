"""Fuzz failures in files this branch may not edit: each is "module.function(argument=mutation)".
Remove a line when it is fixed (the slow fuzz run fails on a listed failure that no longer fails).

The 129 failures once listed for jaxkin/spatial.py are fixed (``jaxkin.numerics.real_array``
checks at each function's entry; regression: test_fuzz_table.py::test_spatial_names_bad_arguments).

Left: 27 in jaxkin/kinematics.py (not this branch's file). The fix, for the lead: at the
entry of ``multi_joint_frame`` check ``R_parent``/``rotation`` with ``real_array(x, name, (3, 3))``
and ``p_parent``/``origin`` with ``real_array(x, name, (3,))`` (None allowed for the parents, as
documented), ``q`` with ``real_array(q, "q", (4,) or (7,))`` by ``kind``; in ``body_frames`` check
``isinstance(model, Model)`` and ``q = real_array(q, "q")`` before ``check_q``.
"""

KNOWN_FAILURES = {
    "jaxkin.kinematics.body_frames(model=None)",
    "jaxkin.kinematics.body_frames(q=None)",
    "jaxkin.kinematics.body_frames(q=string)",
    "jaxkin.kinematics.multi_joint_frame(R_parent=complex)",
    "jaxkin.kinematics.multi_joint_frame(R_parent=empty)",
    "jaxkin.kinematics.multi_joint_frame(R_parent=extra batch axis)",
    "jaxkin.kinematics.multi_joint_frame(R_parent=one element short)",
    "jaxkin.kinematics.multi_joint_frame(R_parent=string)",
    "jaxkin.kinematics.multi_joint_frame(origin=None)",
    "jaxkin.kinematics.multi_joint_frame(origin=complex)",
    "jaxkin.kinematics.multi_joint_frame(origin=empty)",
    "jaxkin.kinematics.multi_joint_frame(origin=extra batch axis)",
    "jaxkin.kinematics.multi_joint_frame(origin=one element short)",
    "jaxkin.kinematics.multi_joint_frame(origin=string)",
    "jaxkin.kinematics.multi_joint_frame(p_parent=None)",
    "jaxkin.kinematics.multi_joint_frame(p_parent=complex)",
    "jaxkin.kinematics.multi_joint_frame(p_parent=empty)",
    "jaxkin.kinematics.multi_joint_frame(p_parent=extra batch axis)",
    "jaxkin.kinematics.multi_joint_frame(p_parent=one element short)",
    "jaxkin.kinematics.multi_joint_frame(p_parent=string)",
    "jaxkin.kinematics.multi_joint_frame(q=None)",
    "jaxkin.kinematics.multi_joint_frame(rotation=None)",
    "jaxkin.kinematics.multi_joint_frame(rotation=complex)",
    "jaxkin.kinematics.multi_joint_frame(rotation=empty)",
    "jaxkin.kinematics.multi_joint_frame(rotation=extra batch axis)",
    "jaxkin.kinematics.multi_joint_frame(rotation=one element short)",
    "jaxkin.kinematics.multi_joint_frame(rotation=string)",
}
