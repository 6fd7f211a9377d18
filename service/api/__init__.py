"""The HTTP API: app factory, one router per resource, dependencies, errors, body limits."""
