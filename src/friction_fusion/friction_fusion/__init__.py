"""friction_fusion package."""
