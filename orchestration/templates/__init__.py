"""The files ``uavcosim new`` writes: working starting points, checked like the package."""
