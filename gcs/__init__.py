"""catenary-gcs ground station: control core, runtime adapters and the `catenary` CLI."""

__version__ = "0.1.0"
