"""What a run leaves: metrics, result files, plots, reports, run folders."""
