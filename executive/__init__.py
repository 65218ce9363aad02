"""The executive: CLI, tick loop on the backend's clock, traces and reports."""
