"""policy package (see ARCHITECTURE in README)."""
