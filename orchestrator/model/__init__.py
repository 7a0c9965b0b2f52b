"""orchestrator.model."""
