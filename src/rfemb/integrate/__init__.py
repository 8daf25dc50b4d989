"""rfemb.integrate."""
