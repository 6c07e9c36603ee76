"""The ring simulator: geometry and state arrays, SUMO through libsumo, its NumPy twin, and one fleet control step."""
