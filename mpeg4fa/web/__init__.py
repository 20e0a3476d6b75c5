"""The web presenter: ``mpeg4fa serve`` (aiohttp) and the browser player (static/)."""

__all__: list[str] = []
