"""Command-line front ends; each sub-module is one console script."""
