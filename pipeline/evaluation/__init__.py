"""Hand-object interaction metrics (MPJPE, PD, IV, C-IoU), FCL collision and the benchmark."""
