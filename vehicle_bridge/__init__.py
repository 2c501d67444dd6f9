"""Links to the vehicles: one asyncio MAVLink link per vehicle, typed telemetry, link health."""
