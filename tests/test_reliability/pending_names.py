"""Public functions listed in the fuzz table without an example yet (explicit, one a line:
a new public function fails test_every_public_function_has_an_entry until it is added here
or given a Fuzz example in fuzz_table.TABLE)."""

PENDING = (
    "jaxkin.batched.local_mesh",
    "jaxkin.batched.mass_matrix",
    "jaxkin.batched.mass_matrix_columns",
    "jaxkin.batched.mass_matrix_flop_count",
    "jaxkin.batched.rnea",
    "jaxkin.batched.rnea_columns",
    "jaxkin.batched.rnea_flop_count",
    "jaxkin.batched.shard_batch",
    "jaxkin.data_paths.external_dir",
    "jaxkin.mechanisms.gait_chain.clinical.gait_from_c3d",
    "jaxkin.mechanisms.gait_chain.markers.read_subject_toml",
)
