"""rfemb.io."""
