"""saeda_model: the trainer side of saeda (SAEDA and its baselines)."""
