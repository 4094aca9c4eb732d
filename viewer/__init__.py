"""Live viewers outside the dashboard: ``arena foxglove`` serves the arena's Zenoh traffic to Foxglove."""
