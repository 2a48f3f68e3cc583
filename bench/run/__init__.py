"""run layer (see bench/__init__.py)."""
