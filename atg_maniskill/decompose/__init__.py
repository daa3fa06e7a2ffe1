"""Automatic subtask decomposition (paper IV-A): discriminator code (synthesized offline or asked of
a VLM), a sandbox to run it, segmentation of the source demos and the object-centric skill library."""
