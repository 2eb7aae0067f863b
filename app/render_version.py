"""The renderer's version, below the domains: a domain's fingerprint records it without importing
the renderer (MuJoCo, the render pool). Bump it when the overlay or the rig change; a domain bumps
its scene's own VERSION."""

VERSION = "5"  # 5: stills rendered over the empty scene (issue 26); 4: labels beside items (23)
