"""GelSight Mini as a camera: source resolution, crop/resize, the capture-thread driver."""
