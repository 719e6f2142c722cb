"""Example files the docs and tests use: a user's own controller module (a plugin), a margins
example, and a simulated rig log."""
