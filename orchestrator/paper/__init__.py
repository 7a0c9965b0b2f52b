"""orchestrator.paper."""
