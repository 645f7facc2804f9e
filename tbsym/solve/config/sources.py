"""The random sources a case file names, as :class:`~tbsym.solve.excitation.sources.RandomSource` objects.

The one place that maps ``excitation.sources`` names to their implementations: a new source
readable from case files adds its builder to :data:`SOURCE_BUILDERS` (and its table to the case
reader); the methods take any list of sources and never branch on a name.
"""

from __future__ import annotations

from tbsym.solve.config.case import Case
from tbsym.solve.excitation.sources import EarthquakeSource, IrregularitySource, RandomSource

#: ``excitation.sources`` name -> the source of a case.
SOURCE_BUILDERS = {
    "earthquake": lambda case: EarthquakeSource(case.earthquake, case.spatial_earthquake, case.truncation),
    "irregularity": lambda case: IrregularitySource(case.irregularity, case.speed, case.steady_start),
}


def case_sources(case: Case) -> list[RandomSource]:
    """The sources of ``case``, in its ``excitation.sources`` order."""
    return [SOURCE_BUILDERS[name](case) for name in case.sources]
