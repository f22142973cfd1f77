"""Interaction datasets: shards, manifest, loading and statistics."""
