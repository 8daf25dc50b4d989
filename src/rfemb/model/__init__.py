"""rfemb.model."""
