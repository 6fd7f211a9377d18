"""One router per resource: jobs, workers, health."""
