"""The job queue: SQLite job store and the scheduler that feeds jobs to an executor."""
