"""Pure control core: geometry, wrench control, adaptive control and tension allocation."""
