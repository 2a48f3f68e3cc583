"""stages layer (see bench/__init__.py)."""
