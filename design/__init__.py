"""hopsweep: design package."""
