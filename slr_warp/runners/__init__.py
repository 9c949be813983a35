"""Training runners: collect, update, log, checkpoint."""
