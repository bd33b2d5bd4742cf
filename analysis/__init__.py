"""Engine-agnostic analysis of trajectories: Poincare sections and frequency-response features (numpy/scipy only)."""
