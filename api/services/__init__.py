"""The service's domain: one module or package per resource; neither FastAPI nor the schemas."""
