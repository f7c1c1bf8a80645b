"""Build helpers of the documentation site (``make docs``)."""
