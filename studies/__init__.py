"""Study scripts: each answers one question with a CSV table."""
