"""segmenters package (see ARCHITECTURE in README)."""
