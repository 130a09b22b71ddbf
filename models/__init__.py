"""The crawler robot models (MJCF), shipped as package data."""
