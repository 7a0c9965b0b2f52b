"""orchestrator.systems."""
