"""hopsweep: sweep package."""
