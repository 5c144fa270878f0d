"""POIs that come and go (``events:``): schema, the timeline, lifetime metrics, the env hooks."""
