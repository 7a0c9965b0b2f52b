"""orchestrator.cosim."""
