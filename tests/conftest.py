"""Shared fixtures for the cross-package tests: an isolated DDS domain per test session."""
