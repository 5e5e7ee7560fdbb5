"""The service's database: the engine and its sessions, the tables, their migrations and one
repository per resource."""
