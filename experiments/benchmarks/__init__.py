"""ascent-gym package."""
