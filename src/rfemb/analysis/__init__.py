"""rfemb.analysis."""
