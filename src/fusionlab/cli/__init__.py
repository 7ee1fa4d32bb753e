"""The ``fusionlab`` command line; the only layer that imports rich."""
