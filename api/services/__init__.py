"""The service's domain: plan jobs, sweeps, the fleet; no HTTP (neither FastAPI nor the schemas)."""
