"""A simulated Misty II: the REST endpoints and WebSocket events the bridge uses, with Misty's validation."""
