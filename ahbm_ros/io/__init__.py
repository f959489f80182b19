"""Files in and out: timeseries CSV, summaries, validation, plots, reports and bags."""
