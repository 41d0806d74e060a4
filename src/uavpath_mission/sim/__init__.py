"""A simulated vehicle for tests and dry runs: ``vehicle.MockVehicle`` (sans-IO, fake-time friendly)."""
