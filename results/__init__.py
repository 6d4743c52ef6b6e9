"""hopsweep: results package."""
