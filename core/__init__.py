"""voxcegar core: grid, abstraction, motion, the model IR and the refinement loop."""
