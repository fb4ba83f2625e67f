"""Skills: task behaviours registered by catalogue name with a manifest."""
