"""The web presenter: ``mpeg4fa serve`` (aiohttp) and the browser player (static/)."""
