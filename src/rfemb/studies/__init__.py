"""rfemb.studies."""
