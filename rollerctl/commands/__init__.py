"""Small CLI commands that talk to a running system over Zenoh."""
