"""The parts of the SQLite job store, one module per concern; :mod:`service.jobs.store` composes
them into :class:`~service.jobs.store.JobStore`."""
