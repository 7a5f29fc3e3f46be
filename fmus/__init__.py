"""FMU sources (pythonfmu slaves) and the step that builds them into FMUs."""
