"""Time and frequency integration of linear systems: batched Newmark, its stability, harmonic steady states, frequency grids."""
