"""Object sources (procedural families, YCB, a user's folder), repair, and the manifest."""
