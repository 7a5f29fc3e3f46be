"""A run of a scenario: the system fitted, the controller attached, the core's execution stepped."""
