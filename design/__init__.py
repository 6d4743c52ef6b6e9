"""hopsweep's design layer, two wings sharing only `design.settings`: `design.search` (design spaces,
scenarios, the searchers) and `design.report` (figures, videos, `hopsweep simulate` and the report)."""
