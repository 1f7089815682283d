"""Image models of simulated cameras: the first renderer, the independent camera model, the stereo rig and
synthetic calibration boards. Deterministic from the generator passed in."""
