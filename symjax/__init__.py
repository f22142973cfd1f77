"""symjax: joint discovery of object and action symbols, in JAX/MJX."""
