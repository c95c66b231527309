"""Public functions listed in the fuzz table without an example yet (explicit, one a line:
a new public function fails test_every_public_function_has_an_entry until it is added here
or given a Fuzz example in fuzz_table.TABLE)."""

# empty (issue 17): the batched kernels, external_dir, gait_from_c3d and
# read_subject_toml have Fuzz examples (fuzz_examples.BATCHED and FILES)
PENDING: tuple = ()
