"""Cross-cutting parts of the service: settings, keys and roles, middleware, metrics, events,
the error table."""
