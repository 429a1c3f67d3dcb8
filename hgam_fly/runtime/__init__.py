"""What a companion computer runs: exported TorchScript actors and their manifests.

Imports torch and the world's observation code, never ``hgam_fly.learning``: an exported actor
loads and runs with torch alone.
"""
