"""Launch files, presets and gains, and the flexlink command line."""
