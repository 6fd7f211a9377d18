"""The worker hands the deployment's time limit to the planner, so certification stops in time."""

from __future__ import annotations

import json

from schemas.examples import load_example
from service.api.app import CERTIFY_SHARE_OF_TIMEOUT, _worker_config
from service.executors.worker import load_problem
from service.settings import Settings


def test_the_job_timeout_becomes_the_plans_time_budget(tmp_path):
    settings = Settings(data_dir=tmp_path, job_timeout=50.0)
    config = _worker_config(settings)
    assert config.time_budget == CERTIFY_SHARE_OF_TIMEOUT * 50.0
    _, problem = load_problem(json.dumps(load_example("straight")), config)
    assert problem.options.time_budget == config.time_budget
