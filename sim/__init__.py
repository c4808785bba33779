"""The simulator: plant, simulated firmware, software camera, composed as a world on a virtual clock."""
