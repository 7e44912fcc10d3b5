"""Presentation: pygame rendering, figures (matplotlib) and videos."""
