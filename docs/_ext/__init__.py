"""The documentation's own Sphinx hooks (not part of the package)."""
