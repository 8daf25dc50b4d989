"""rfemb.dynamics."""
