"""`lambert-tutorial bench`: the benchmark's stages, the timing of the update's kernels, and the torch-ac baseline
run beside ours. Only the stage names live here, so that the command line lists them without loading the rest."""

STAGES = ("matmul_gflops", "lambert", "vector_env_steps_per_s", "end_to_end", "versus_torch_ac", "jobs", "subnormals")
