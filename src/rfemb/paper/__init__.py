"""rfemb.paper."""
