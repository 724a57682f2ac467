"""Offline studies run by ``make reproduce``."""
