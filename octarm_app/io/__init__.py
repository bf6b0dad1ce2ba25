"""File formats: trajectory CSV with its JSON sidecar, preset files."""
