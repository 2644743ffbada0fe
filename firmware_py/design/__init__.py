"""firmware_py/design."""
