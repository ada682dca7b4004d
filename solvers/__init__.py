"""Built-in solver adapters, one file per backend (registered as entry points)."""
