"""Benchmarks. Each prints one JSON object; ``python -m bench`` runs them all."""
