"""The system layer: SSP reading, scenarios, fitting FMUs to a system, units checks."""
