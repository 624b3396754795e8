"""road_classifier package."""
