"""experiments/reports."""
