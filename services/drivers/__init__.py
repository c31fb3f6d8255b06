"""Hardware drivers behind one joint-command / joint-state interface."""
