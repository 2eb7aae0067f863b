"""HTTP layer: participant pages (pages.py), JSON API (api.py), state images (images.py)."""
