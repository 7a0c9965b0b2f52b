"""orchestrator.suite."""
