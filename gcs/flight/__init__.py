"""The flight adapters: the asyncio runtime around the mission step, preflight, the box pose source,
links from config. No simulator, no numba."""
