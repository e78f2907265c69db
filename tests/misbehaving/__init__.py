"""A model whose step misbehaves as a model's bug can, for the separate-process tests."""
