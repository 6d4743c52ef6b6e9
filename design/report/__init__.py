"""The report wing: a run folder or a few designs as figures, videos and an HTML/Markdown report."""
