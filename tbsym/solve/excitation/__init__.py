"""The random and recorded inputs: spectra, modulation, the earthquake (coherent and spatially varying), track irregularities, seeded sampling, input sets of the engine."""
