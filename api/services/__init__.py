"""The service's domain: one module or package per resource (plan jobs, sweeps, the fleet,
flights); no HTTP (neither FastAPI nor the schemas)."""
