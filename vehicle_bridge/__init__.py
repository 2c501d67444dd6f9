"""MAVLink links to the vehicles (one per vehicle). Arrives with the mission runtime."""
