"""lang package (see ARCHITECTURE in README)."""
