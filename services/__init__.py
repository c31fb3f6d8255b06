"""Processes that own the network around the pure controller: the controller and the bridge."""
